"""Rebuilding and dropping pymunk spaces must never abort the interpreter.

pymunk 7 can free a space and its constraints in an order that removes a
constraint twice, and Chipmunk then aborts the whole process (seen from
``vservo run circle``: exit 134).  The plants empty a space before dropping it;
this runs many resets and garbage collections in a child process, so an abort
shows up as its exit code rather than killing the test session.
"""

import subprocess
import sys
import textwrap


def test_many_resets_and_collections_do_not_abort():
    code = textwrap.dedent("""
        import gc, random
        import robots
        random.seed(0)
        fb, tr = robots.five_bar(), robots.three_rrr()
        plants = [(fb.plant(), fb), (tr.plant(), tr)]
        for k in range(60):
            for p, m in plants:
                p.reset(m.home())
                p.step([0.01] * p.n_active, 5)
            if k % 7 == 0:
                m = fb if random.random() < 0.5 else tr
                plants.append((m.plant(), m))
                plants.pop(0)[0].reset()
            gc.collect()
        del plants
        gc.collect()
        print("ok")
    """)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.strip() == "ok"

