"""The compiled kernels never index outside their arrays: ``tests/camera/test_kernels.py`` again,
with numba's bounds checking on (an out-of-range index then raises IndexError instead of reading
or writing memory it should not).  Its own process and cache, since the check is compiled in."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path


def test_kernels_stay_inside_their_arrays(tmp_path):
    env = dict(os.environ, NUMBA_BOUNDSCHECK="1", NUMBA_CACHE_DIR=str(tmp_path / "numba"))
    here = Path(__file__).resolve().parent
    res = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                          str(here / "test_kernels.py")], env=env, capture_output=True, text=True,
                         cwd=here.parent.parent, timeout=600)
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    assert " passed" in res.stdout
