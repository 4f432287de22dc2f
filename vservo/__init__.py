"""vservo: a camera-in-the-loop visual-servoing lab."""

from vsbase.errors import (
    ConfigurationRefused,
    FrameSourceError,
    ParameterError,
    SimulationDiverged,
    SingularConfiguration,
    TrackingLost,
    UnreachablePoint,
    VServoError,
)

__version__ = "0.1.0"
