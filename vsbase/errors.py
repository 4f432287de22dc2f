"""The one exception hierarchy of the lab.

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

Each class carries its exit code (the one place the mapping is written, read by
:func:`exit_code_for`): ``ParameterError`` 2, ``ConfigurationRefused`` 3, the
run-time faults (``TrackingLost``, ``LeftSafeRegion``, ``SimulationDiverged``,
``SingularConfiguration`` raised during a run) 4, ``RunInterrupted`` 130.
"""

from __future__ import annotations

__all__ = ["EXIT_OK", "EXIT_INVALID", "EXIT_REFUSED", "EXIT_FAULT", "EXIT_INTERRUPTED", "exit_code_for",
           "VServoError", "ParameterError", "FrameSourceError", "UnreachablePoint", "ConfigurationRefused",
           "SingularConfiguration", "TrackingLost", "SimulationDiverged", "RunInterrupted", "LeftSafeRegion"]

#: the command line's exit codes
EXIT_OK, EXIT_INVALID, EXIT_REFUSED, EXIT_FAULT, EXIT_INTERRUPTED = 0, 2, 3, 4, 130


def exit_code_for(exc: BaseException | None) -> int:
    """The exit code of a run that ended with ``exc`` (None: success; an unexpected exception: a fault)."""
    if exc is None:
        return EXIT_OK
    if isinstance(exc, KeyboardInterrupt):
        return EXIT_INTERRUPTED
    return getattr(exc, "exit_code", EXIT_FAULT) if isinstance(exc, VServoError) else EXIT_FAULT


class VServoError(Exception):
    """Base class of every error raised on purpose by the lab."""

    exit_code = EXIT_FAULT


class ParameterError(VServoError, ValueError):
    """Invalid user input; the message names the field, the value and what is allowed.

    ``key`` is the name of the field as data (``"exposure_s"``, or the dotted
    configuration key ``"camera.exposure_s"``), None when the error is not about one
    field; the checkers of :mod:`vsbase.params` set it to the name they were given.
    """

    exit_code = EXIT_INVALID

    def __init__(self, message: str = "", key: str | None = None):
        super().__init__(message)
        self.key = key


class FrameSourceError(ParameterError):
    """A recorded video or image folder that cannot be read (path and reason in the message)."""


class UnreachablePoint(ParameterError):
    """A Cartesian point the robot cannot reach."""


class ConfigurationRefused(VServoError):
    """A controller configuration refused by its stability certificate."""

    exit_code = EXIT_REFUSED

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

    exit_code = EXIT_INTERRUPTED


class LeftSafeRegion(VServoError):
    """The end-effector left the run's safety region (:mod:`vservo.safety`); the run stops there."""
