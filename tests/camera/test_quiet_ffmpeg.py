"""A broken video gives vservo's message alone: FFmpeg's own stderr (``moov atom not found``) is not printed."""

from __future__ import annotations

import subprocess
import sys

import numpy as np

from camera import Recorder


def test_truncated_mp4_prints_only_vservos_message(tmp_path):
    path = tmp_path / "clip.mp4"
    with Recorder(path, 50.0, (64, 64), color=True) as rec:
        for k in range(20):
            rec.write(np.full((64, 64, 3), 10 * k, np.uint8), k / 50.0)
    cut = tmp_path / "cut.mp4"
    cut.write_bytes(path.read_bytes()[:2000])            # no moov atom: FFmpeg complains on its own stderr
    proc = subprocess.run([sys.executable, "-m", "vservo.cli", "replay", str(cut), "--out", str(tmp_path / "r")],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2
    assert proc.stderr.startswith("vservo: error: "), proc.stderr
    assert "moov" not in proc.stderr
