"""The one exception hierarchy of the lab (DESIGN.md §2).

::

    VServoError
    ├── ParameterError (ValueError)     bad user input: names the field, value, allowed
    │   ├── FrameSourceError             a video/image source that cannot be used
    │   └── UnreachablePoint             a point outside the robot's workspace
    ├── ConfigurationRefused             a configuration the stability certificate refuses
    ├── SingularConfiguration            the robot is at (or too near) a singularity
    ├── TrackingLost                     the marker was lost for longer than the policy allows
    ├── LeftSafeRegion                   the end-effector left the run's safety region
    ├── SimulationDiverged               NaN state, loop-closure gap past tolerance, ...
    └── RunInterrupted                   the user stopped the run (Ctrl-C); the log is kept

The CLI maps ``ParameterError`` to exit code 2, ``ConfigurationRefused`` to 3 and
the run-time faults (``TrackingLost``, ``LeftSafeRegion``, ``SimulationDiverged``,
``SingularConfiguration`` raised during a run) to 4, ``RunInterrupted`` to 130.
"""

from __future__ import annotations


class VServoError(Exception):
    """Base class of every error raised on purpose by the lab."""


class ParameterError(VServoError, ValueError):
    """Invalid user input; the message names the field, the value and what is allowed."""


class FrameSourceError(ParameterError):
    """A recorded video or image folder that cannot be read (path and reason in the message)."""


class UnreachablePoint(ParameterError):
    """A Cartesian point the robot cannot reach."""


class ConfigurationRefused(VServoError):
    """A controller configuration refused by its stability certificate."""

    def __init__(self, message: str, certificate: object | None = None):
        super().__init__(message)
        self.certificate = certificate


class SingularConfiguration(VServoError):
    """The robot is at, or too close to, a serial or parallel singularity."""


class TrackingLost(VServoError):
    """The tracker has not seen the marker for longer than the policy's timeout."""


class SimulationDiverged(VServoError):
    """The simulated plant left its valid domain (non-finite state, open loop closure)."""


class RunInterrupted(VServoError):
    """The user interrupted a run (Ctrl-C); the log up to that point is kept."""


class LeftSafeRegion(VServoError):
    """The end-effector left the run's safety region (:mod:`vservo.safety`); the run stops there."""
