"""The circle experiment run again and again in one process never aborts (the pymunk teardown).

See ``tests/robots/test_plant_lifecycle.py`` for the plant-level check and the cause.
"""

import subprocess
import sys
import textwrap


def test_repeated_circle_runs_in_one_process_do_not_abort(tmp_path):
    # the case that aborted (2 runs in 3 before the fix): the CTC circle run several times in one
    # process, each plant reset by the runner while the previous spaces are collected
    code = textwrap.dedent(f"""
        import shutil
        from vservo import cli
        for i in range(6):
            shutil.rmtree({str(tmp_path / "r")!r}, ignore_errors=True)
            rc = cli.main(["run", "circle", "--quiet", "--out", {str(tmp_path / "r")!r},
                           "--set", "trajectory.period_s=8", "--set", "duration_s=0.3"])
            assert rc == 0, rc
        print("ok")
    """)
    for _ in range(2):  # each child aborted with probability ≈ 2/3 before the fix
        proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
        assert proc.returncode == 0, proc.stderr[-2000:]
        assert proc.stdout.strip().endswith("ok")

