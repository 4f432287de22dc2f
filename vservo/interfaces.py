"""The small interfaces through which ``vservo`` reaches robots, cameras and controllers.

``vservo`` never imports a concrete robot or camera: the runner
(:mod:`vservo.loop`) and the controllers see only these protocols.  The
conformance checks in ``tests/vservo/test_conformance.py`` run every plant,
sensor and controller of the project through them.

Frames: ``W`` is the world (robot-base) frame, the robot plane z = 0, metres.
Image quantities are OpenCV pixels (u right, v down, integer values at pixel
centres).  Variable names carry the frame: ``p_WE`` is the end-effector E in W.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol, runtime_checkable

import numpy as np

from vsbase.measurement import Measurement


@runtime_checkable
class Plant(Protocol):
    """A simulated robot, advanced by the runner in integer ticks of ``physics_dt_s``.

    Gymnasium-like contract: :meth:`reset` puts the plant in a known state,
    :meth:`step` advances it with a torque held constant (zero-order hold)."""

    physics_dt_s: float          #: physics (substep) period [s]
    n_active: int                #: number of actuated joints
    tau_max_Nm: np.ndarray       #: (n_active,) actuator torque limits [N·m]
    encoder_resolution_rad: np.ndarray  #: (n_active,) one encoder count [rad] (0 = ideal)

    def reset(self, q: Sequence[float] | None = None, qd: Sequence[float] | None = None) -> None:
        """Loop-consistent configuration from active angles ``q`` [rad] and rates ``qd`` [rad/s]."""

    def step(self, tau_Nm: np.ndarray, n_substeps: int = 1) -> None:
        """Advance ``n_substeps * physics_dt_s`` with the actuator torques ``tau_Nm`` held."""

    @property
    def t_s(self) -> float: ...
    @property
    def q(self) -> np.ndarray: ...           # (n_active,) true active angles [rad]
    @property
    def qd(self) -> np.ndarray: ...          # (n_active,) true active rates [rad/s]
    @property
    def p_WE(self) -> np.ndarray: ...        # (2,) true end-effector position [m]

    def loop_gap_m(self) -> float:
        """Largest loop-closure gap [m] (0 for a serial or analytic plant)."""


@runtime_checkable
class Sensor(Protocol):
    """A camera + image processing chain that turns end-effector positions into features."""

    frame_period_s: float        #: time between captures [s]
    exposure_s: float            #: exposure time [s] (0 = instantaneous)
    latency_s: float             #: capture-to-controller delay [s]
    blur_samples: int            #: positions sampled over the exposure (>= 1)

    def reset(self, rng: np.random.Generator) -> None: ...

    def capture(self, t_s: float, p_WE_samples: np.ndarray) -> Measurement:
        """Process one frame; ``p_WE_samples`` (k, 2) [m] are the positions over the exposure."""


@runtime_checkable
class Controller(Protocol):
    """A control law updated every ``control_dt_s``.

    ``measure`` is called when a frame arrives (visual controllers update their
    filters there); ``step`` at every control tick with the encoder readings.
    ``log_columns`` / ``log_values`` add named columns to the run's log."""

    control_dt_s: float
    log_columns: tuple[str, ...]

    def reset(self) -> None: ...

    def measure(self, t_s: float, m: Measurement) -> None: ...

    def step(self, t_s: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Actuator torques [N·m], shape (n_active,)."""

    def log_values(self) -> Sequence[float]: ...
