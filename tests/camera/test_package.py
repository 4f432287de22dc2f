"""Package boundaries: ``camera`` depends on ``vsbase`` only, and exports its public names."""

from __future__ import annotations

import subprocess
import sys

import camera


def test_camera_never_imports_vservo_robots_or_experiments():
    code = ("import sys, camera, camera.sources, camera.replay, camera.record; "
            "bad = sorted(m for m in sys.modules if m.split('.')[0] in ('vservo', 'robots', 'experiments')); "
            "print(','.join(bad))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""


def test_public_names_are_exported():
    for name in camera.__all__:
        assert hasattr(camera, name), name
    for name in ("PinholeCamera", "Renderer", "Tracker", "CameraSensor", "FrameFaults", "open_source",
                 "Recorder", "track_source", "write_features_csv", "FeatureTable"):
        assert name in camera.__all__
