"""YAML configuration: the pydantic schema.

Every length is in m, angle in rad, mass in kg, inertia in kg m^2.  Unknown
fields are rejected; a missing or non-physical value raises
:class:`coopctl.errors.ConfigError` naming the field.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator

from coopctl.model.grasp import grasp_directions

Vec3 = Annotated[list[float], Field(min_length=3, max_length=3)]


class _Strict(BaseModel):
    # NaN and infinity are refused where they are read: a NaN gravity or length
    # otherwise surfaces far away, as a LAPACK failure or a "singular" arm.
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class PlacementConfig(_Strict):
    """A placement: position [m] and roll-pitch-yaw [rad] (Rz Ry Rx)."""

    position: Vec3 = [0.0, 0.0, 0.0]
    rpy: Vec3 = [0.0, 0.0, 0.0]


class MDHRowConfig(_Strict):
    """One row of a Khalil modified-DH table with the link's inertial parameters."""

    sigma: Literal[0, 1, 2]
    gamma: float = 0.0
    b: float = 0.0
    alpha: float = 0.0
    d: float = 0.0
    theta: float = 0.0
    r: float = 0.0
    XX: float = 0.0
    XY: float = 0.0
    XZ: float = 0.0
    YY: float = 0.0
    YZ: float = 0.0
    ZZ: float = 0.0
    MX: float = 0.0
    MY: float = 0.0
    MZ: float = 0.0
    M: float = 0.0


class IKConfig(_Strict):
    """Inverse kinematics of the grasp frame."""

    method: Literal["planar_3r", "newton"] = "newton"
    elbow: Literal["positive", "negative", "any"] = "any"
    elbow_joint: int = Field(1, ge=0)
    q_init: list[float] | None = None
    tolerance: float = Field(1e-12, gt=0)
    max_iterations: int = Field(100, ge=1)


class URDFConfig(_Strict):
    """A URDF file: ``path`` relative to the config file, or to ``package``'s share folder."""

    path: str
    package: str | None = None


class ArmConfig(_Strict):
    """One arm: a modified-DH table or a URDF, its base, joints and IK."""

    name: str
    base: PlacementConfig = PlacementConfig()
    mdh: list[MDHRowConfig] | None = None
    urdf: URDFConfig | None = None
    grasp_frame: str | None = None
    actuated: list[bool] | None = None
    ik: IKConfig = IKConfig()


class RigidObjectConfig(_Strict):
    """A rigid object: mass, centre of mass in R_p, inertia about the centre of mass.

    ``inertia`` is either I_zz (a number, for planar systems: the tensor is
    taken as I_zz times identity) or the full 3x3 tensor in R_p axes.
    """

    type: Literal["rigid"]
    mass: float
    com: Vec3 = [0.0, 0.0, 0.0]
    inertia: float | list[Vec3]


class SectionConfig(_Strict):
    """Beam cross-section: a solid rectangle (height in-plane along y, width along z)
    or given properties [m^2, m^4]."""

    type: Literal["rectangle", "general"] = "rectangle"
    height: float | None = None
    width: float | None = None
    area: float | None = None
    iy: float | None = None
    iz: float | None = None
    torsion: float | None = None


class MaterialConfig(_Strict):
    """Material: Young's modulus E [Pa], shear modulus G [Pa] or Poisson's ratio nu,
    density [kg/m^3]; optionally the yield strength [Pa], the limit on the bending
    stress a run reports (:mod:`coopctl.model.model_range`)."""

    E: float
    density: float
    G: float | None = None
    nu: float | None = None
    yield_strength: float | None = Field(None, gt=0.0)


class ModesConfig(_Strict):
    """Modal reduction: basis, number N of elastic coordinates, rigid-mode threshold."""

    basis: Literal["free_free", "craig_bampton"] = "free_free"
    count: int | None = None
    zero_ratio: float = Field(1e-5, gt=0.0, lt=1.0)


class DampingConfig(_Strict):
    """Modal damping: a ratio (one, or one per mode) or Rayleigh (alpha [1/s], beta [s])."""

    ratio: float | list[float] | None = None
    rayleigh: Annotated[list[float], Field(min_length=2, max_length=2)] | None = None


class BeamObjectConfig(_Strict):
    """A straight Euler-Bernoulli beam along R_p's x axis, centred on R_p."""

    type: Literal["beam"]
    length: float
    section: SectionConfig
    material: MaterialConfig
    elements: int
    modes: ModesConfig
    damping: DampingConfig | None = None
    evaluation: Literal["fast", "projection"] = "fast"


class FEFileObjectConfig(_Strict):
    """An FE model exported to .npz (arrays M, K, nodes), path relative to the config."""

    type: Literal["fe_file"]
    path: str
    modes: ModesConfig
    damping: DampingConfig | None = None
    evaluation: Literal["fast", "projection"] = "fast"


class PartConfig(_Strict):
    """A rigid part of an articulated object; ``node`` is its attachment point
    (default its centre of mass)."""

    name: str
    mass: float
    com: Vec3
    inertia: float | list[Vec3]
    node: Vec3 | None = None


class JointConfig(_Strict):
    """A compliant joint between two parts: stiffness (and damping) per direction,
    (x, y, rz) planar or (x, y, z, rx, ry, rz) spatial, R_p axes."""

    parts: Annotated[list[str], Field(min_length=2, max_length=2)]
    position: Vec3
    stiffness: list[float]
    damping: list[float] | None = None


class ArticulatedObjectConfig(_Strict):
    """Rigid parts joined by compliant joints."""

    type: Literal["articulated"]
    parts: list[PartConfig]
    joints: list[JointConfig]
    modes: ModesConfig = ModesConfig()
    damping: DampingConfig | None = None
    evaluation: Literal["fast", "projection"] = "fast"


ObjectConfig = Annotated[
    RigidObjectConfig | BeamObjectConfig | FEFileObjectConfig | ArticulatedObjectConfig,
    Field(discriminator="type"),
]


class GraspConfig(_Strict):
    """The grasp of one arm: type, point and orientation on the object."""

    arm: str
    type: str | list[str]
    position: Vec3
    rpy: Vec3 = [0.0, 0.0, 0.0]
    load_share: float | None = None

    @field_validator("type")
    @classmethod
    def _known(cls, v: str | list[str]) -> str | list[str]:
        grasp_directions(v if isinstance(v, str) else tuple(v))
        return v


class NominalConfig(_Strict):
    """Nominal pose of R_p: (x, y, theta) planar, or position + rpy spatial."""

    pose: list[float] | None = None
    position: Vec3 | None = None
    rpy: Vec3 = [0.0, 0.0, 0.0]


class LimitsConfig(_Strict):
    """Numerical limits of the model."""

    max_jacobian_condition: float = Field(1e6, gt=1.0)
    rank_tolerance: float = Field(1e-9, gt=0.0, lt=1.0)


class ExciteConfig(_Strict):
    """Initial excitation of one elastic mode: its peak nodal displacement [m].

    ``shape: object``: the object's own modal coordinate ``mode`` (a free-free mode
    moves the grasp nodes, so the arms start displaced too); ``locked``: the
    ``mode``-th mode of the closed chain with every joint locked (the grasps stay
    where they are, the arms start at rest at their equilibrium joints).
    """

    mode: int = Field(1, ge=1)
    deflection: float
    shape: Literal["object", "locked"] = "object"


class InitialConfig(_Strict):
    """Initial state of the plant (defaults: nominal pose, at rest, static deflection)."""

    pose: list[float] | None = None
    position: Vec3 | None = None
    rpy: Vec3 = [0.0, 0.0, 0.0]
    twist: list[float] | None = None
    q_e: list[float] | None = None
    qd_e: list[float] | None = None
    equilibrium: bool = True
    excite: ExciteConfig | None = None


class MismatchConfig(_Strict):
    """How the plant differs from the model: scale factors, mode count, grasp offsets [m]."""

    mass_scale: float = Field(1.0, gt=0.0)
    stiffness_scale: float = Field(1.0, gt=0.0)
    damping_scale: float = Field(1.0, ge=0.0)
    modes: int | None = Field(None, ge=1)
    grasp_offsets: list[Vec3] | None = None


class PushConfig(_Strict):
    """An external wrench at R_p's origin, world axes (d values) [N, N m]."""

    wrench: list[float]
    start: float = Field(ge=0.0)
    duration: float = Field(gt=0.0)


class SensingConfig(_Strict):
    """Delay [s] and noise standard deviations of what the controller sees."""

    delay: float = Field(0.0, ge=0.0)
    pose_noise: float = Field(0.0, ge=0.0)
    twist_noise: float = Field(0.0, ge=0.0)
    q_e_noise: float = Field(0.0, ge=0.0)
    qd_e_noise: float = Field(0.0, ge=0.0)


class PlantConfig(_Strict):
    """The simulated plant: step, initial state, mismatch, disturbances, sensing.  In a
    closed-loop run the plant takes ``period / dt`` steps of ``dt`` [s] per control
    period (the torque held over them); ``dt`` must divide the period."""

    dt: float = Field(1e-3, gt=0.0)
    initial: InitialConfig = InitialConfig()
    mismatch: MismatchConfig = MismatchConfig()
    pushes: list[PushConfig] = []
    torque_noise: float = Field(0.0, ge=0.0)
    sensing: SensingConfig = SensingConfig()
    seed: int = 0
    energy_bound: float = Field(1e3, gt=0.0)


class DistributionConfig(_Strict):
    """The torque-distribution QP: weights, limits [N m, N or N m] and solver."""

    solver: str = "proxqp"
    w_internal: float = 1.0
    w_effort: float = 1e-6
    w_rate: float = 0.0
    w_motion_slack: float = 1e6
    tau_limit: float | list[float] | None = None
    tau_min: list[float] | None = None
    tau_max: list[float] | None = None
    wrench_min: list[float] | None = None
    wrench_max: list[float] | None = None
    rate_limit: float | list[float] | None = None
    friction: float | None = None
    min_normal: float = 0.0
    max_iter: int = Field(1000, ge=1, description="iteration cap of one QP solve")
    time_limit: float | None = Field(
        None, gt=0.0,
        description="CPU-time cap of one tick's QP solves [s]; default one control period")


class GainsConfig(_Strict):
    """Object-space PD gains [1/s^2, 1/s] and the elastic task's gains."""

    kp: float | list[float] = 400.0
    kd: float | list[float] = 40.0
    elastic_kp: float = 400.0
    elastic_kd: float = 40.0
    elastic_ki: float = 0.0
    joint_kp: float | list[float] = Field(2000.0, description="flexible class: joint PD [N m/rad]")
    joint_kd: float | list[float] = Field(100.0, description="flexible class: [N m s/rad]")


class LQRConfig(_Strict):
    """The elastic LQR of the flexible class (see :func:`coopctl.control.lqr.design_discrete_lqr`):
    weights on the pose error [1/m^2], the twist [s^2/m^2], the elastic energy of the
    weighted ``modes`` (indices from 0; default all), the torque [1/(N m)^2] and its
    increment per tick; re-designed when the reference moves ``redesign_distance``
    [m or rad] from the last design pose."""

    pose_weight: float = Field(10.0, ge=0.0)
    velocity_weight: float = Field(0.1, ge=0.0)
    elastic_weight: float = Field(1000.0, ge=0.0)
    torque_weight: float = Field(1e-3, gt=0.0)
    rate_weight: float = Field(0.3, ge=0.0)
    modes: list[int] | None = None
    redesign_distance: float = Field(0.02, gt=0.0)
    integral_weight: float = Field(0.0, ge=0.0)


class ControllerConfig(_Strict):
    """The controller: rate [Hz], gains, QP and internal-wrench demand (named basis); for
    a flexible object its own modal basis (``modes``, default the object's) and the
    elastic LQR (``lqr``, none: joint PD hold only)."""

    rate: float = Field(1000.0, gt=0.0)
    gains: GainsConfig = GainsConfig()
    distribution: DistributionConfig = DistributionConfig()
    internal_demand: list[float] = []
    modes: ModesConfig | None = None
    lqr: LQRConfig | None = None


class ReferenceConfig(_Strict):
    """The object's reference: ``hold``, ``minimum_jerk`` to ``goal`` (offsets from the
    nominal pose, task coordinates [m, rad]) or ``periodic`` about the nominal pose."""

    type: Literal["hold", "minimum_jerk", "periodic"] = "hold"
    goal: list[float] | None = None
    start: float = Field(0.0, ge=0.0)
    duration: float = Field(1.0, gt=0.0)
    amplitude: list[float] | None = None
    frequency: float = Field(1.0, gt=0.0)


class RunConfig(_Strict):
    """How long the closed loop runs [s]."""

    duration: float = Field(1.0, gt=0.0)


class SystemConfig(_Strict):
    """Top-level system configuration."""

    name: str
    task: Literal["planar", "spatial"]
    gravity: Vec3 = [0.0, 0.0, -9.81]
    arms: list[ArmConfig] = Field(min_length=1)
    object: ObjectConfig
    grasps: list[GraspConfig]
    nominal: NominalConfig
    limits: LimitsConfig = LimitsConfig()
    plant: PlantConfig = PlantConfig()
    controller: ControllerConfig = ControllerConfig()
    reference: ReferenceConfig = ReferenceConfig()
    run: RunConfig = RunConfig()
