"""The top-level :class:`SystemConfig` and its cell sections: grasps, nominal pose, limits, run."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, field_validator

from coopctl.config.schema.arms import ArmConfig
from coopctl.config.schema.base import StrictSection, Vec3, prose
from coopctl.config.schema.controller import ControllerConfig, ReferenceConfig
from coopctl.config.schema.objects import ObjectConfig
from coopctl.config.schema.plant import PlantConfig
from coopctl.model.grasp import grasp_directions


class GraspConfig(StrictSection):
    """The grasp of one arm: type, point and orientation on the object."""

    arm: str = Field(description=prose("""
        Name of the arm that holds the object here (``arms.<i>.name``); one grasp per arm."""))
    type: str | list[str] = Field(description=prose("""
        Wrench components the grasp transmits, as grasp-frame directions: ``weld`` (all six),
        ``planar`` (tx, ty, rz), ``point`` (tx, ty, tz), one direction (``tx``, ``ty``, ``tz``,
        ``rx``, ``ry``, ``rz``) or a list of them."""))
    position: Vec3 = Field(description=prose("""
        Grasp point in R_p at rest [m], (x, y, z); on a deformable object, an FE node."""))
    rpy: Vec3 = Field([0.0, 0.0, 0.0], description=prose("""
        Orientation of the grasp frame in R_p: roll, pitch, yaw [rad], composed Rz Ry Rx."""))
    load_share: float | None = Field(None, description=prose("""
        Share mu_i of the object's motion wrench this grasp carries (non-squeezing split), > 0,
        summing to 1; for every grasp or none; None: equal shares."""))

    @field_validator("type")
    @classmethod
    def _known(cls, v: str | list[str]) -> str | list[str]:
        grasp_directions(v if isinstance(v, str) else tuple(v))
        return v


class NominalConfig(StrictSection):
    """Nominal pose of R_p: (x, y, theta) planar, or position + rpy spatial."""

    pose: list[float] | None = Field(None, description=prose("""
        Planar system (required): (x [m], y [m], theta [rad]) of R_p in the world frame; None for a
        spatial system."""))
    position: Vec3 | None = Field(None, description=prose("""
        Spatial system (required): position of R_p's origin in the world frame [m], (x, y, z); None
        for a planar system."""))
    rpy: Vec3 = Field([0.0, 0.0, 0.0], description=prose("""
        Spatial system: orientation of R_p in the world frame, roll, pitch, yaw [rad], composed Rz
        Ry Rx; a planar system ignores it."""))


class LimitsConfig(StrictSection):
    """Numerical limits of the model."""

    max_jacobian_condition: float = Field(1e6, gt=1.0, description=prose("""
        Largest 1-norm condition number of an arm's grasp Jacobian accepted at a state; beyond it
        the arm is singular there."""))
    rank_tolerance: float = Field(1e-9, gt=0.0, lt=1.0, description=prose("""
        Rank threshold of W_s relative to its largest singular value: sets the object's class and
        the internal wrenches (null space of W_s)."""))


class RunConfig(StrictSection):
    """How long the closed loop runs [s], and the bound that ends an unstable run."""

    duration: float = Field(1.0, gt=0.0, description=prose("""
        Simulated time of a closed-loop run [s], a whole number of control periods."""))
    max_elastic_energy: float | None = Field(None, gt=0.0, description=prose("""
        Vibration energy [J] past which the run ends as diverged (exit 3); None: 100
        times the first tick's vibration energy, at least 1 J (0.01 J times 100).  A
        torque beyond the controller's limits ends the run as diverged too."""))


class SystemConfig(StrictSection):
    """Top-level system configuration."""

    name: str = Field(description=prose("""
        Name of the system, shown by ``coopctl describe``, in a run's recording and on the
        validation plots."""))
    task: Literal["planar", "spatial"] = Field(description=prose("""
        ``planar`` (d = 3: x, y and the rotation about z, motion in the world x-y plane) or
        ``spatial`` (d = 6)."""))
    gravity: Vec3 = Field([0.0, 0.0, -9.81], description=prose("""
        Gravity acceleration in world axes [m/s^2], (x, y, z); a planar cell moves in x-y, so
        gravity along z does no work."""))
    arms: list[ArmConfig] = Field(min_length=1, description=prose("""
        The arms, at least one, with unique names."""))
    object: ObjectConfig = Field(description="The held object, of the kind its ``type`` names.")
    grasps: list[GraspConfig] = Field(description="One per arm, in any order (each names its arm).")
    nominal: NominalConfig = Field(description=prose("""
        The object's nominal pose: the default initial state and the centre of every reference."""))
    limits: LimitsConfig = Field(LimitsConfig(), description=prose("""
        Thresholds of the singularity and rank tests."""))
    backend: Literal["auto", "compiled", "python"] = Field("auto", description=prose("""
        Who evaluates the closed chain's terms, direct dynamics, closure (``state_at``) and
        the plant's step: ``compiled`` (the C++ core built at install, an error if it is
        missing), ``python`` (the readable reference implementation, its direct dynamics
        11 to 16 times slower and its plant step 14 to 19 times) or ``auto`` (the core where it
        is built, else Python). Both give the same numbers to round-off
        (docs/compiled-core.md)."""))
    plant: PlantConfig = Field(PlantConfig(), description=prose("""
        What a closed-loop run and ``coopctl validate`` simulate."""))
    controller: ControllerConfig = Field(ControllerConfig(), description=prose("""
        What drives the arms in a closed-loop run."""))
    reference: ReferenceConfig = Field(ReferenceConfig(), description=prose("""
        What the object follows in a closed-loop run."""))
    run: RunConfig = Field(RunConfig(), description="Settings of a closed-loop run.")
