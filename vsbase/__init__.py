"""Shared base of the vservo lab: the error hierarchy and validated parameters.

``vsbase`` sits below every other package (``robots``, ``camera``, ``vservo``,
``experiments``) so that they can share one exception hierarchy and one way of
declaring frozen, validated parameter dataclasses without ``robots`` or
``camera`` importing ``vservo``.
"""

from vsbase.errors import (
    ConfigurationRefused,
    FrameSourceError,
    LeftSafeRegion,
    ParameterError,
    RunInterrupted,
    SimulationDiverged,
    SingularConfiguration,
    TrackingLost,
    UnreachablePoint,
    VServoError,
)

__all__ = [
    "VServoError",
    "ParameterError",
    "TrackingLost",
    "LeftSafeRegion",
    "SingularConfiguration",
    "UnreachablePoint",
    "SimulationDiverged",
    "FrameSourceError",
    "ConfigurationRefused",
    "RunInterrupted",
]
