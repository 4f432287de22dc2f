"""`vservo run circle --video` writes the video its line promises (drawn from the log: no camera in the loop)."""

from __future__ import annotations

import json

import cv2
import numpy as np

from vservo.cli import main


def test_circle_video_from_the_log(tmp_path):
    out = tmp_path / "circle"
    assert main(["run", "circle", "--set", "duration_s=0.5", "--video", "--no-plots", "--quiet",
                 "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert "camera.mp4" in summary["files"]
    assert not any("--video" in n for n in summary["notes"])      # no "no video is written" note
    cap = cv2.VideoCapture(str(out / "camera.mp4"))
    frames = []
    while True:
        ok, f = cap.read()
        if not ok:
            break
        frames.append(f)
    assert len(frames) == 26                                       # 0.5 s at 50 frames/s, both ends
    assert cap.get(cv2.CAP_PROP_FPS) == 50.0
    # the five-bar's links are drawn (bright pixels well away from the text line at the top)
    assert np.count_nonzero(frames[10][40:, :, 0] > 100) > 200
    sidecar = (out / "camera.frames.csv").read_text().splitlines()
    assert len(sidecar) == 27
