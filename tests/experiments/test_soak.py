"""Soak: 200 runs in one process and 50 in parallel worker processes — no crash (the pymunk teardown abort
found earlier would end a child with SIGABRT), resident memory bounded, identical logs for identical seeds.

Slow (a few minutes): deselected by default; run it with ``python -m pytest -m slow tests/experiments/test_soak.py -s``
(``-s`` prints the figures).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

CHILD = textwrap.dedent('''
    import hashlib, json, os, sys, tempfile
    from concurrent.futures import ProcessPoolExecutor

    from vservo import experiment
    from vservo.session import default_out_dir, execute

    SETS = ["duration_s=0.2", "faults.drop_prob=0.1", "faults.latency_jitter_s=0.0004"]

    def rss_mb():
        with open("/proc/self/status") as fh:
            return next(int(line.split()[1]) for line in fh if line.startswith("VmRSS")) / 1024.0

    def run_one(args):
        root, seed = args
        exp = experiment.get("square")
        cfg = exp.resolve_config(None, [*SETS, f"seed={seed}"])
        o = execute(exp, cfg, default_out_dir("soak", root), progress=False, plots=False, echo=lambda s: None)
        assert o.exit_code == 0, o.summary.get("error")
        return seed, hashlib.sha256(o.result.log.data.tobytes()).hexdigest(), os.getpid(), rss_mb()

    if __name__ == "__main__":
        root, n_serial, n_parallel = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
        serial = [run_one((root, i % 5)) for i in range(n_serial)]
        with ProcessPoolExecutor(max_workers=2) as pool:
            parallel = list(pool.map(run_one, [(root, i % 5) for i in range(n_parallel)]))
        print(json.dumps({"serial": serial, "parallel": parallel}))
''')


@pytest.mark.slow
def test_soak_200_runs_in_one_process_and_50_in_parallel_processes(tmp_path):
    script = tmp_path / "soak.py"
    script.write_text(CHILD)
    proc = subprocess.run([sys.executable, str(script), str(tmp_path / "runs"), "200", "50"], cwd=tmp_path,
                          env={**os.environ, "PYTHONPATH": str(ROOT)}, capture_output=True, text=True, timeout=1800)
    assert proc.returncode == 0, proc.stderr[-3000:]  # no crash (an abort would be -6)
    r = json.loads(proc.stdout.strip().splitlines()[-1])
    serial, parallel = r["serial"], r["parallel"]
    assert len(serial) == 200 and len(parallel) == 50
    # identical seeds, identical logs: within the process, and across the worker processes
    by_seed: dict[int, set[str]] = {}
    for seed, digest, _, _ in serial + parallel:
        by_seed.setdefault(seed, set()).add(digest)
    assert sorted(by_seed) == [0, 1, 2, 3, 4] and all(len(d) == 1 for d in by_seed.values())
    assert len({d for ds in by_seed.values() for d in ds}) == 5  # and different seeds differ
    # memory: after a warm-up of 20 runs (caches, compiled kernels), RSS grows by less than 25 MB over 180 runs
    rss = [m for *_, m in serial]
    growth = rss[-1] - rss[19]
    per_worker: dict[int, list[float]] = {}
    for _, _, pid, m in parallel:
        per_worker.setdefault(pid, []).append(m)
    worker_growth = max(ms[-1] - ms[min(4, len(ms) - 1)] for ms in per_worker.values())
    print(f"\nsoak: RSS {rss[0]:.1f} MB after run 1, {rss[19]:.1f} MB after 20, {rss[-1]:.1f} MB after 200 "
          f"(growth over runs 20-200: {growth:.2f} MB); {len(per_worker)} worker processes, largest growth "
          f"after their 5th run {worker_growth:.2f} MB; {len(list((tmp_path / 'runs').iterdir()))} run directories")
    assert growth < 25.0 and worker_growth < 25.0
    assert len(list((tmp_path / "runs").iterdir())) == 250  # one directory per run, none shared
