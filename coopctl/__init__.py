"""coopctl: dynamic models and control of several arms holding one object.

The closed-chain model follows Long, Khalil and Martinet (ICAR 2015).  The package
is layered, each layer importing only the ones before it (the import contract in
``pyproject.toml``, checked by ``lint-imports`` in CI):

* :mod:`coopctl.model`: arms, grasps, objects, the cooperative system and its
  dynamic models;
* :mod:`coopctl.control`: references, the torque-distribution QP, LQR design, the
  per-class controllers;
* :mod:`coopctl.sim`: the plant, the closed loop and its metrics, the linearised loop;
* :mod:`coopctl.config`: the YAML schema and the builders of systems, plants and loops;
* :mod:`coopctl.app`: run folders, recordings, sweeps, validation, the command line.

:mod:`coopctl.errors` is below all of them and :mod:`coopctl.testing` (independent
reference models, used by ``coopctl validate`` and the tests) imports none of them.
The public names below are loaded on first use, so ``import coopctl`` is fast.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from coopctl.errors import (
    ConfigError,
    CoopctlError,
    DimensionError,
    ModelError,
    SimulationDivergedError,
    SingularConfigurationError,
    SingularSystemError,
    UnreachableGraspError,
)

__version__ = "0.1.0"

#: Public name -> the module that defines it (imported on first access).
_LAZY: dict[str, str] = {
    "RunSummary": "coopctl.app.experiment",
    "run_experiment": "coopctl.app.experiment",
    "write_recording": "coopctl.app.recording",
    "SweepResult": "coopctl.app.sweep_table",
    "sweep": "coopctl.app.sweep",
    "TuneResult": "coopctl.app.tune_report",
    "tune": "coopctl.app.tune",
    "TuneSpace": "coopctl.app.tune_space",
    "load_space": "coopctl.app.tune_space",
    "PoseBound": "coopctl.control.pose_bound",
    "pose_bound_model": "coopctl.control.pose_bound",
    "pose_lower_bound": "coopctl.control.pose_bound",
    "ValidationReport": "coopctl.app.validation",
    "validate": "coopctl.app.validation",
    "ClosedLoopSetup": "coopctl.config.loop_builder",
    "build_closed_loop": "coopctl.config.loop_builder",
    "controller_from_config": "coopctl.config.loop_builder",
    "linearize_loop": "coopctl.config.loop_builder",
    "run_closed_loop": "coopctl.config.loop_builder",
    "load_config": "coopctl.config.parsing",
    "parse_config": "coopctl.config.parsing",
    "plant_from_config": "coopctl.config.plant_builder",
    "plant_from_plant_config": "coopctl.config.plant_builder",
    "SystemConfig": "coopctl.config.schema.system",
    "build_system": "coopctl.config.system_builder",
    "load_system": "coopctl.config.system_builder",
    "ArticulatedController": "coopctl.control.controller",
    "Controller": "coopctl.control.controller",
    "FlexibleController": "coopctl.control.flexible_controller",
    "FlexibleDesignPoint": "coopctl.control.flexible_design",
    "RigidController": "coopctl.control.rigid_controller",
    "TickResult": "coopctl.control.tick",
    "TickStatus": "coopctl.control.tick",
    "Gains": "coopctl.control.controller",
    "LQRSettings": "coopctl.control.lqr",
    "ModalProjection": "coopctl.control.modal_projection",
    "design_flexible_lqr": "coopctl.control.flexible_design",
    "DistributionProblem": "coopctl.control.distribution_qp",
    "DistributionResult": "coopctl.control.distribution_types",
    "DistributionSettings": "coopctl.control.distribution_types",
    "TorqueDistributor": "coopctl.control.distribution",
    "build_distribution": "coopctl.control.distribution_qp",
    "DiscreteLQR": "coopctl.control.lqr",
    "LQRDesign": "coopctl.control.lqr",
    "Linearization": "coopctl.control.linearization",
    "design_discrete_lqr": "coopctl.control.lqr",
    "design_lqr": "coopctl.control.lqr",
    "linearize": "coopctl.control.linearization",
    "Hold": "coopctl.control.trajectory",
    "MinimumJerk": "coopctl.control.trajectory",
    "Periodic": "coopctl.control.trajectory",
    "ReferencePoint": "coopctl.control.trajectory",
    "pose_error": "coopctl.control.trajectory",
    "Arm": "coopctl.model.arms",
    "ArmTerms": "coopctl.model.arms",
    "IKSettings": "coopctl.model.arms",
    "arm_terms": "coopctl.model.arms",
    "solve_ik": "coopctl.model.arms",
    "static_equilibrium": "coopctl.model.equilibrium",
    "GRASP_TYPES": "coopctl.model.grasp",
    "Grasp": "coopctl.model.grasp",
    "selection_matrix": "coopctl.model.grasp",
    "InternalBasis": "coopctl.model.internal",
    "MDHRow": "coopctl.model.mdh",
    "build_mdh_model": "coopctl.model.mdh",
    "ObjectModel": "coopctl.model.objects",
    "RigidObject": "coopctl.model.objects",
    "Pose": "coopctl.model.pose",
    "ReducedModel": "coopctl.model.reduced",
    "ClosedChainTerms": "coopctl.model.state",
    "DirectDynamicsResult": "coopctl.model.state",
    "SystemState": "coopctl.model.state",
    "CooperativeSystem": "coopctl.model.system",
    "SystemData": "coopctl.model.workspace",
    "LinearClosedLoop": "coopctl.sim.linear_loop",
    "LinearResponse": "coopctl.sim.linear_loop",
    "LoopModel": "coopctl.sim.linear_loop",
    "close_linear_loop": "coopctl.sim.linear_loop",
    "ClosedLoopResult": "coopctl.sim.result",
    "RunMetrics": "coopctl.sim.metrics",
    "TickRecord": "coopctl.sim.result",
    "close_loop": "coopctl.sim.loop",
    "Measurement": "coopctl.sim.signals",
    "Plant": "coopctl.sim.plant",
    "Push": "coopctl.sim.signals",
    "Sensing": "coopctl.sim.signals",
    "Trajectory": "coopctl.sim.trajectory",
    "run": "coopctl.sim.plant",
}


def __getattr__(name: str) -> Any:
    """Load a public name's module on first access (PEP 562)."""
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'coopctl' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))


if TYPE_CHECKING:
    from coopctl.app.experiment import RunSummary, run_experiment
    from coopctl.app.recording import write_recording
    from coopctl.app.sweep import sweep
    from coopctl.app.sweep_table import SweepResult
    from coopctl.app.tune import tune
    from coopctl.app.tune_report import TuneResult
    from coopctl.app.tune_space import TuneSpace, load_space
    from coopctl.app.validation import ValidationReport, validate
    from coopctl.config.loop_builder import (
        ClosedLoopSetup,
        build_closed_loop,
        controller_from_config,
        linearize_loop,
        run_closed_loop,
    )
    from coopctl.config.parsing import load_config, parse_config
    from coopctl.config.plant_builder import plant_from_config, plant_from_plant_config
    from coopctl.config.schema.system import SystemConfig
    from coopctl.config.system_builder import build_system, load_system
    from coopctl.control.controller import (
        ArticulatedController,
        Controller,
        Gains,
        TickResult,
        TickStatus,
    )
    from coopctl.control.distribution import TorqueDistributor
    from coopctl.control.distribution_qp import DistributionProblem, build_distribution
    from coopctl.control.distribution_types import DistributionResult, DistributionSettings
    from coopctl.control.flexible_controller import FlexibleController
    from coopctl.control.flexible_design import FlexibleDesignPoint, design_flexible_lqr
    from coopctl.control.linearization import Linearization, linearize
    from coopctl.control.lqr import (
        DiscreteLQR,
        LQRDesign,
        LQRSettings,
        design_discrete_lqr,
        design_lqr,
    )
    from coopctl.control.modal_projection import ModalProjection
    from coopctl.control.pose_bound import PoseBound, pose_bound_model, pose_lower_bound
    from coopctl.control.rigid_controller import RigidController
    from coopctl.control.trajectory import Hold, MinimumJerk, Periodic, ReferencePoint, pose_error
    from coopctl.model.arms import Arm, ArmTerms, IKSettings, arm_terms, solve_ik
    from coopctl.model.equilibrium import static_equilibrium
    from coopctl.model.grasp import GRASP_TYPES, Grasp, selection_matrix
    from coopctl.model.internal import InternalBasis
    from coopctl.model.mdh import MDHRow, build_mdh_model
    from coopctl.model.objects import ObjectModel, RigidObject
    from coopctl.model.pose import Pose
    from coopctl.model.reduced import ReducedModel
    from coopctl.model.state import ClosedChainTerms, DirectDynamicsResult, SystemState
    from coopctl.model.system import CooperativeSystem
    from coopctl.model.workspace import SystemData
    from coopctl.sim.linear_loop import (
        LinearClosedLoop,
        LinearResponse,
        LoopModel,
        close_linear_loop,
    )
    from coopctl.sim.loop import close_loop
    from coopctl.sim.metrics import RunMetrics
    from coopctl.sim.plant import Plant, run
    from coopctl.sim.result import ClosedLoopResult, TickRecord
    from coopctl.sim.signals import Measurement, Push, Sensing
    from coopctl.sim.trajectory import Trajectory

__all__ = [
    "ArticulatedController",
    "FlexibleController",
    "FlexibleDesignPoint",
    "RigidController",
    "TickResult",
    "TickStatus",
    "Arm",
    "ArmTerms",
    "ClosedChainTerms",
    "ClosedLoopResult",
    "ReducedModel",
    "RunMetrics",
    "TickRecord",
    "ClosedLoopSetup",
    "ConfigError",
    "Controller",
    "CoopctlError",
    "CooperativeSystem",
    "DimensionError",
    "DirectDynamicsResult",
    "DiscreteLQR",
    "DistributionProblem",
    "DistributionResult",
    "DistributionSettings",
    "GRASP_TYPES",
    "Gains",
    "Grasp",
    "Hold",
    "IKSettings",
    "InternalBasis",
    "LQRDesign",
    "LQRSettings",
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
    "Pose",
    "Push",
    "ReferencePoint",
    "RigidObject",
    "RunSummary",
    "Sensing",
    "SimulationDivergedError",
    "SingularConfigurationError",
    "SingularSystemError",
    "SweepResult",
    "TuneResult",
    "TuneSpace",
    "PoseBound",
    "SystemConfig",
    "SystemData",
    "SystemState",
    "TorqueDistributor",
    "Trajectory",
    "UnreachableGraspError",
    "ValidationReport",
    "arm_terms",
    "build_closed_loop",
    "build_distribution",
    "build_mdh_model",
    "build_system",
    "close_linear_loop",
    "close_loop",
    "controller_from_config",
    "design_discrete_lqr",
    "design_flexible_lqr",
    "design_lqr",
    "linearize",
    "linearize_loop",
    "load_config",
    "load_system",
    "parse_config",
    "plant_from_config",
    "plant_from_plant_config",
    "pose_error",
    "run",
    "run_closed_loop",
    "run_experiment",
    "selection_matrix",
    "solve_ik",
    "static_equilibrium",
    "sweep",
    "tune",
    "load_space",
    "pose_bound_model",
    "pose_lower_bound",
    "validate",
    "write_recording",
]
