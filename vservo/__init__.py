"""vservo: a camera-in-the-loop visual-servoing lab.

The control side of the lab: the lead filter, the torque map, references,
IBVS-PID and computed-torque laws, the stability certificate, the closed-loop
runner and the CLI.  Robots live in ``robots``, cameras in ``camera``, the
papers' experiments in ``experiments``.
"""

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
from vservo.certificate import Certificate, certify, certify_controller
from vservo.ctc import (
    EXPERIMENTAL_GAINS,
    SIMULATION_GAINS,
    ComputedTorque,
    CTCGains,
    DesiredJointMotion,
    JointPID,
    JointPIDGains,
)
from vservo.filters import FirstOrderLag, LeadFilter, discretize, lead_filter_ss
from vservo.ibvs import IBVSPID, IBVSPIDGains, IBVSPIDOptions, check_handedness
from vservo.loop import LoopOptions, LoopState, RunResult, Simulator, run_loop
from vservo.references import (
    CartesianCircle,
    CartesianCircleParams,
    ConstantReference,
    ImageCircleParams,
    ImageCircleReference,
    SquareWaveParams,
    SquareWaveReference,
    StepParams,
    StepReference,
)
from vservo.torque_map import torque_map, torque_map_info

__version__ = "0.1.0"

__all__ = [
    "VServoError", "ParameterError", "FrameSourceError", "UnreachablePoint", "ConfigurationRefused",
    "SingularConfiguration", "TrackingLost", "SimulationDiverged",
    "LeadFilter", "FirstOrderLag", "lead_filter_ss", "discretize", "torque_map", "torque_map_info",
    "IBVSPID", "IBVSPIDGains", "IBVSPIDOptions", "check_handedness",
    "ComputedTorque", "JointPID", "CTCGains", "JointPIDGains", "DesiredJointMotion",
    "SIMULATION_GAINS", "EXPERIMENTAL_GAINS",
    "SquareWaveParams", "SquareWaveReference", "StepParams", "StepReference", "ImageCircleParams",
    "ImageCircleReference", "ConstantReference", "CartesianCircleParams", "CartesianCircle",
    "Certificate", "certify", "certify_controller", "LoopOptions", "RunResult", "run_loop",
    "Simulator", "LoopState",
]
