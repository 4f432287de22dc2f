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


def test_damaged_frames_print_no_ffmpeg_lines_while_decoding(tmp_path):
    import os

    from tests.camera import footage as fg

    rng = np.random.default_rng(2)
    video = fg.write_video(tmp_path / "clip.avi", [fg.frame(fg.uneven(), [(u, v, fg.R_PX)], rng=rng)
                                                   for u, v in fg.path(20)], "MJPG")
    data = bytearray(video.read_bytes())
    for k in range(5):                     # garbage inside the JPEG data of some frames: the container still opens
        at = len(data) // 3 + k * len(data) // 12
        data[at:at + 64] = rng.integers(0, 256, 64, dtype=np.uint8).tobytes()
    video.write_bytes(bytes(data))
    env = {k: v for k, v in os.environ.items() if not k.startswith("OPENCV_FFMPEG_")}
    proc = subprocess.run([sys.executable, "-m", "vservo.cli", "replay", str(video), "--out", str(tmp_path / "r")],
                          capture_output=True, text=True, timeout=300, env=env)
    assert proc.returncode == 0, proc.stderr
    assert " @ 0x" not in proc.stderr and "mjpeg" not in proc.stderr, proc.stderr   # "[mjpeg @ 0x…] bad vlc"
