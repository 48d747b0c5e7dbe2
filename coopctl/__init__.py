"""coopctl: dynamic models and control of several arms holding one object.

The closed-chain model follows Long, Khalil and Martinet (ICAR 2015).
"""

from .arms import Arm, ArmTerms, IKSettings, arm_terms, solve_ik
from .config import SystemConfig, build_system, load_config, load_system, parse_config
from .controller import (
    ClosedLoopResult,
    Controller,
    Gains,
    ModalProjection,
    close_loop,
    controller_from_config,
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
from .grasp import GRASP_TYPES, Grasp, selection_matrix
from .internal import InternalBasis
from .lqr import Linearization, LQRDesign, design_lqr, linearize
from .mdh import MDHRow, build_mdh_model
from .objects import ObjectModel, RigidObject
from .plant import Measurement, Plant, Push, Sensing, Trajectory, run, static_equilibrium
from .system import (
    ClosedChainTerms,
    CooperativeSystem,
    DirectDynamicsResult,
    SystemState,
)
from .trajectory import Hold, MinimumJerk, Periodic, ReferencePoint, pose_error

__version__ = "0.1.0"

__all__ = [
    "GRASP_TYPES",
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
    "Linearization",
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
    "close_loop",
    "controller_from_config",
    "design_lqr",
    "linearize",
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
