"""coopctl: dynamic models and control of several arms holding one object.

The closed-chain model follows Long, Khalil and Martinet (ICAR 2015).
"""

from .arms import Arm, ArmTerms, IKSettings, arm_terms, solve_ik
from .config import SystemConfig, build_system, load_config, load_system, parse_config
from .controller import (
    ClosedLoopResult,
    ClosedLoopSetup,
    Controller,
    Gains,
    LQRSettings,
    ModalProjection,
    build_closed_loop,
    close_loop,
    controller_from_config,
    design_flexible_lqr,
    run_closed_loop,
)
from .distribution import (
    DistributionProblem,
    DistributionResult,
    DistributionSettings,
    TorqueDistributor,
    build_distribution,
)
from .errors import (
    ConfigError,
    CoopctlError,
    DimensionError,
    ModelError,
    SimulationDivergedError,
    SingularConfigurationError,
    SingularSystemError,
    UnreachableGraspError,
)
from .experiment import RunSummary, run_experiment
from .grasp import GRASP_TYPES, Grasp, selection_matrix
from .internal import InternalBasis
from .linear_loop import (
    LinearClosedLoop,
    LinearResponse,
    LoopModel,
    close_linear_loop,
    linearize_loop,
)
from .lqr import DiscreteLQR, Linearization, LQRDesign, design_discrete_lqr, design_lqr, linearize
from .mdh import MDHRow, build_mdh_model
from .objects import ObjectModel, RigidObject
from .plant import Measurement, Plant, Push, Sensing, Trajectory, run, static_equilibrium
from .sweep import SweepResult, sweep
from .system import (
    ClosedChainTerms,
    CooperativeSystem,
    DirectDynamicsResult,
    SystemState,
)
from .trajectory import Hold, MinimumJerk, Periodic, ReferencePoint, pose_error
from .validation import ValidationReport, validate

__version__ = "0.1.0"


def __getattr__(name: str) -> object:
    """``coopctl.write_recording`` without importing rerun at ``import coopctl``."""
    if name == "write_recording":
        from .recording import write_recording
        return write_recording
    raise AttributeError(f"module 'coopctl' has no attribute {name!r}")


__all__ = [
    "GRASP_TYPES",
    "ClosedLoopSetup",
    "DiscreteLQR",
    "LQRSettings",
    "RunSummary",
    "SweepResult",
    "ValidationReport",
    "build_closed_loop",
    "design_discrete_lqr",
    "run_experiment",
    "sweep",
    "validate",
    "write_recording",
    "Arm",
    "ArmTerms",
    "ClosedChainTerms",
    "ClosedLoopResult",
    "Controller",
    "ConfigError",
    "CoopctlError",
    "CooperativeSystem",
    "DimensionError",
    "DistributionProblem",
    "DistributionResult",
    "DistributionSettings",
    "DirectDynamicsResult",
    "Gains",
    "Grasp",
    "Hold",
    "IKSettings",
    "InternalBasis",
    "LQRDesign",
    "LinearClosedLoop",
    "LinearResponse",
    "Linearization",
    "LoopModel",
    "MDHRow",
    "Measurement",
    "MinimumJerk",
    "ModalProjection",
    "ModelError",
    "ObjectModel",
    "Periodic",
    "Plant",
    "Push",
    "ReferencePoint",
    "RigidObject",
    "Sensing",
    "SimulationDivergedError",
    "SingularConfigurationError",
    "SingularSystemError",
    "SystemConfig",
    "SystemState",
    "TorqueDistributor",
    "Trajectory",
    "UnreachableGraspError",
    "arm_terms",
    "build_distribution",
    "build_mdh_model",
    "build_system",
    "close_linear_loop",
    "close_loop",
    "controller_from_config",
    "design_flexible_lqr",
    "design_lqr",
    "linearize",
    "linearize_loop",
    "load_config",
    "load_system",
    "parse_config",
    "pose_error",
    "run",
    "run_closed_loop",
    "selection_matrix",
    "solve_ik",
    "static_equilibrium",
]
