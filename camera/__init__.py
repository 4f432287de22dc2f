"""camera: the synthetic pinhole camera, renderer, sub-pixel tracker, frame sources and replay.

Public names::

    PinholeCamera                       camera.pinhole   full OpenCV model, .planar(), .handedness
    RenderStyle, Renderer               camera.render    marker disc, links, target, blur, noise
    TrackerParams, TrackResult, Tracker camera.tracker   threshold + moments centroid, ROI
    FrameFaults, CameraSensor           camera.sensor    the Sensor of vservo/contracts.py
    FrameSource, VideoFileSource, ImageFolderSource, DeviceSource, open_source   camera.sources
    Recorder, read_sidecar, sidecar_path                 camera.record
    FeatureTable, track_source, write_features_csv, read_features_csv   camera.replay
    PlanarFit, fit_planar_camera, fit_problems          camera.calibrate  planar camera from point pairs
    load_opencv_calibration, undistort_px               camera.lens       lens distortion (OpenCV K, dist)

``camera`` depends on ``vsbase`` only (never on ``vservo``, ``robots`` or ``experiments``).
"""

from camera.calibrate import PlanarFit, fit_planar_camera, fit_problems
from camera.lens import load_opencv_calibration, undistort_px
from camera.pinhole import PinholeCamera
from camera.record import SIDECAR_COLUMNS, Recorder, read_sidecar, sidecar_path
from camera.render import Renderer, RenderStyle
from camera.replay import FEATURE_COLUMNS, FeatureTable, read_features_csv, track_source, write_features_csv
from camera.sensor import CameraSensor, FrameFaults
from camera.sources import DeviceSource, FrameSource, ImageFolderSource, VideoFileSource, natural_key, open_source
from camera.tracker import Tracker, TrackerParams, TrackResult

__all__ = [
    "PinholeCamera",
    "RenderStyle", "Renderer",
    "TrackerParams", "TrackResult", "Tracker",
    "FrameFaults", "CameraSensor",
    "FrameSource", "VideoFileSource", "ImageFolderSource", "DeviceSource", "open_source", "natural_key",
    "Recorder", "read_sidecar", "sidecar_path", "SIDECAR_COLUMNS",
    "FeatureTable", "track_source", "write_features_csv", "read_features_csv", "FEATURE_COLUMNS",
    "PlanarFit", "fit_planar_camera", "fit_problems", "load_opencv_calibration", "undistort_px",
]
