"""YAML configuration: the pydantic schema.

Every length is in m, angle in rad, mass in kg, inertia in kg m^2.  Unknown
fields are rejected; a missing or non-physical value raises
:class:`coopctl.errors.ConfigError` naming the field.

A section with a runtime counterpart (a frozen dataclass of a lower layer:
:class:`~coopctl.model.mdh.MDHRow`, :class:`~coopctl.model.arms.IKSettings`,
:class:`~coopctl.control.distribution.DistributionSettings`,
:class:`~coopctl.control.controller.Gains`, :class:`~coopctl.control.lqr.LQRSettings`,
:class:`~coopctl.sim.plant.Sensing`, :class:`~coopctl.sim.plant.Push`) takes its
defaults from that class, and the builders copy it with :func:`to_runtime`: the
runtime class is the one source of every default (``tests/config/test_settings.py``
checks the pairs).
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING, Annotated, Any, Literal, TypeVar

from pydantic import BaseModel, ConfigDict, Field, field_validator

from coopctl.control.controller import Gains
from coopctl.control.distribution import DistributionSettings
from coopctl.control.lqr import LQRSettings
from coopctl.model.arms import IKSettings
from coopctl.model.grasp import grasp_directions
from coopctl.model.mdh import MDHRow
from coopctl.sim.plant import Sensing

if TYPE_CHECKING:
    from _typeshed import DataclassInstance

Vec3 = Annotated[list[float], Field(min_length=3, max_length=3)]


_Runtime = TypeVar("_Runtime", bound="DataclassInstance")


def to_runtime(cls: type[_Runtime], section: BaseModel, **overrides: Any) -> _Runtime:
    """Return the runtime settings ``cls`` (a dataclass) of a validated config section.

    Every field of ``cls`` that ``section`` has under the same name is copied as it
    is; ``overrides`` give the transformed ones (vectors broadcast, a tuple for a
    list, a value computed from another section); a field in neither keeps the
    runtime default.  Config-only fields are not passed.

    Raises
    ------
    TypeError
        If an override names no field of ``cls`` (a programming error).
    """
    names = [f.name for f in dataclasses.fields(cls) if f.init]
    unknown = sorted(set(overrides) - set(names))
    if unknown:
        raise TypeError(f"{cls.__name__} has no field {unknown}")
    copied = {n: getattr(section, n) for n in names
              if n in type(section).model_fields and n not in overrides}
    return cls(**copied, **overrides)


def _plain(default: object) -> Any:
    """Return a runtime default for a config field whose runtime type is wider.

    The runtime class also takes an array (a list here) or a tuple (``q_init``); its
    default must be a plain number or None, a value of the config's own type too.
    """
    if default is not None and not isinstance(default, int | float):
        raise TypeError(f"runtime default {default!r} is not a number or None")
    return default


class _Strict(BaseModel):
    # NaN and infinity are refused where they are read: a NaN gravity or length
    # otherwise surfaces far away, as a LAPACK failure or a "singular" arm.
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class PlacementConfig(_Strict):
    """A placement: position [m] and roll-pitch-yaw [rad] (Rz Ry Rx)."""

    position: Vec3 = Field(
        [0.0, 0.0, 0.0],
        description="Position of the placed frame's origin in the world frame [m], (x, y, z).")
    rpy: Vec3 = Field(
        [0.0, 0.0, 0.0],
        description="Orientation in the world frame: roll, pitch, yaw [rad], composed "
        "Rz(yaw) Ry(pitch) Rx(roll).")


class MDHRowConfig(_Strict):
    """One row of a Khalil modified-DH table with the link's inertial parameters."""

    # Defaults from MDHRow; ``sigma`` is required on both sides (a Literal here, an int
    # there).
    sigma: Literal[0, 1, 2] = Field(
        description="Kind of frame j: 0 revolute joint (variable ``theta``), 1 prismatic joint "
        "(variable ``r``), 2 fixed frame; the last row must be fixed: it is the grasp frame.")
    gamma: float = Field(
        MDHRow.gamma,
        description="Rotation about z of frame j-1 [rad], the first factor of Rot_z(gamma) "
        "Trans_z(b) Rot_x(alpha) Trans_x(d) Rot_z(theta) Trans_z(r), frame j in frame j-1.")
    b: float = Field(MDHRow.b, description="Translation along z of frame j-1, after ``gamma`` [m].")
    alpha: float = Field(
        MDHRow.alpha,
        description="Rotation about the x axis reached after ``gamma`` and ``b`` [rad].")
    d: float = Field(
        MDHRow.d,
        description="Translation along that x axis [m]; the ``planar_3r`` IK takes the link "
        "lengths from the four rows' ``d``.")
    theta: float = Field(
        MDHRow.theta,
        description="Rotation about z of frame j [rad]; for a revolute row (sigma 0) the joint "
        "value is added to it.")
    r: float = Field(
        MDHRow.r,
        description="Translation along z of frame j [m]; for a prismatic row (sigma 1) the "
        "joint value is added to it.")
    XX: float = Field(
        MDHRow.XX,
        description="Link j's inertia tensor, element xx [kg m^2], about the origin of frame j "
        "(not the centre of mass), frame j axes (Khalil's convention).")
    XY: float = Field(
        MDHRow.XY,
        description="Inertia tensor element xy [kg m^2], about the origin of frame j, frame j "
        "axes: the tensor is [[XX, XY, XZ], [XY, YY, YZ], [XZ, YZ, ZZ]].")
    XZ: float = Field(
        MDHRow.XZ,
        description="Inertia tensor element xz [kg m^2], about the origin of frame j, frame j "
        "axes.")
    YY: float = Field(
        MDHRow.YY,
        description="Inertia tensor element yy [kg m^2], about the origin of frame j, frame j "
        "axes.")
    YZ: float = Field(
        MDHRow.YZ,
        description="Inertia tensor element yz [kg m^2], about the origin of frame j, frame j "
        "axes.")
    ZZ: float = Field(
        MDHRow.ZZ,
        description="Inertia tensor element zz [kg m^2], about the origin of frame j, frame j "
        "axes (the only one a planar motion uses).")
    MX: float = Field(
        MDHRow.MX,
        description="First moment of mass along x of frame j [kg m]: ``M`` times the x of the "
        "link's centre of mass in frame j.")
    MY: float = Field(
        MDHRow.MY,
        description="First moment of mass along y of frame j [kg m]: ``M`` times the centre of "
        "mass's y.")
    MZ: float = Field(
        MDHRow.MZ,
        description="First moment of mass along z of frame j [kg m]: ``M`` times the centre of "
        "mass's z.")
    M: float = Field(
        MDHRow.M,
        description="Mass of link j [kg], >= 0; a massless link must have zero first moments "
        "and inertia.")


class IKConfig(_Strict):
    """Inverse kinematics of the grasp frame."""

    method: Literal["planar_3r", "newton"] = Field(
        IKSettings.method,
        description="``newton``: damped Newton on the grasp-frame pose error, warm-started; "
        "``planar_3r``: closed form, for a DH arm of three revolute rows and a fixed tool row "
        "with alpha = gamma = b = r = theta = 0.")
    # Differs by design: IKSettings.elbow is the sign (+1, -1; 0 for "any", its
    # default), which system_builder maps from these names.  ``q_init`` is a list here,
    # a tuple there.
    elbow: Literal["positive", "negative", "any"] = Field(
        "any",
        description="Sign required of the elbow joint's value, or ``any`` for no requirement; "
        "for ``planar_3r`` it picks the branch (``any``: the positive one).")
    elbow_joint: int = Field(
        IKSettings.elbow_joint, ge=0,
        description="Index (from 0, in the arm's joint order) of the elbow joint that ``elbow`` "
        "applies to; below the arm's joint count.")
    q_init: list[float] | None = Field(
        _plain(IKSettings.q_init),
        description="Warm start of the Newton iteration [rad or m per joint], one value per "
        "joint of the arm; None: the model's neutral configuration.")
    tolerance: float = Field(
        IKSettings.tolerance, gt=0,
        description="Residual at which Newton stops [m and rad]: the norm of the matched "
        "components of the grasp-frame position and rotation errors.")
    max_iterations: int = Field(
        IKSettings.max_iterations, ge=1,
        description="Newton iteration limit; a pose not reached within it is unreachable.")


class URDFConfig(_Strict):
    """A URDF file: ``path`` relative to the config file, or to ``package``'s share folder."""

    path: str = Field(
        description="Path of the URDF file: relative to the config file's folder or, with "
        "``package``, to ``cmeel.prefix/share/<package>/`` of that installed package.")
    package: str | None = Field(
        None,
        description="Name of the installed Python distribution whose share folder holds "
        "``path`` (e.g. ``example-robot-data``); None: ``path`` is relative to the config file.")


class ArmConfig(_Strict):
    """One arm: a modified-DH table or a URDF, its base, joints and IK."""

    name: str = Field(
        description="Name of the arm, unique among the arms; ``grasps.<i>.arm`` refers to it, "
        "and it prefixes a DH arm's joint and frame names (``<name>_grasp``).")
    base: PlacementConfig = Field(
        PlacementConfig(),
        description="Placement of the arm's base in the world frame: frame 0 of its DH table, "
        "or applied to a URDF model's root joints and frames.")
    mdh: list[MDHRowConfig] | None = Field(
        None,
        description="The arm's modified-DH table, one row per frame, frame 1 first, the last "
        "row the fixed grasp frame; give exactly one of ``mdh`` and ``urdf`` (None: the URDF).")
    urdf: URDFConfig | None = Field(
        None,
        description="The arm's URDF model; give exactly one of ``mdh`` and ``urdf`` (None: the "
        "DH table).")
    grasp_frame: str | None = Field(
        None,
        description="Name of the frame of the arm's model that holds the object; required for "
        "a URDF arm; None for a DH arm: its last row's frame ``<name>_grasp``.")
    actuated: list[bool] | None = Field(
        None,
        description="One flag per joint of the arm, in joint order: true for a motorised "
        "joint, false for a passive one; None: every joint actuated.")
    ik: IKConfig = Field(
        IKConfig(), description="How the arm's joints are found from its grasp-frame pose.")


class RigidObjectConfig(_Strict):
    """A rigid object: mass, centre of mass in R_p, inertia about the centre of mass.

    ``inertia`` is either I_zz (a number, for planar systems: the tensor is
    taken as I_zz times identity) or the full 3x3 tensor in R_p axes.
    """

    type: Literal["rigid"] = Field(description="Object kind: a rigid body.")
    mass: float = Field(description="Mass of the object [kg].")
    com: Vec3 = Field(
        [0.0, 0.0, 0.0], description="Centre of mass in the object frame R_p [m], (x, y, z).")
    inertia: float | list[Vec3] = Field(
        description="Inertia about the centre of mass [kg m^2]: a number I_zz (the tensor "
        "I_zz times identity, for planar systems) or the 3x3 tensor in R_p axes.")


class SectionConfig(_Strict):
    """Beam cross-section: a solid rectangle or given properties.

    A solid rectangle (height in-plane along y, width along z) or given
    properties [m^2, m^4].
    """

    type: Literal["rectangle", "general"] = Field(
        "rectangle",
        description="``rectangle``: a solid rectangle from ``height`` and ``width``; "
        "``general``: the given ``area``, ``iy``, ``iz`` and ``torsion``.")
    height: float | None = Field(
        None,
        description="Side along R_p's y, in a planar beam's plane [m]; required for a "
        "rectangle; for a general section optional: half of it is the outer-fibre distance of "
        "the reported bending stress; None: not given.")
    width: float | None = Field(
        None,
        description="Side along R_p's z [m]; required for a rectangle; for a general section "
        "optional, as ``height``; None: not given.")
    area: float | None = Field(
        None,
        description="Area A [m^2] of a general section (required there, > 0); a rectangle "
        "ignores it.")
    iy: float | None = Field(
        None,
        description="Second moment of area about the section's y axis [m^4] (bending of a "
        "spatial beam in x-z) of a general section (required there, > 0); a rectangle ignores "
        "it.")
    iz: float | None = Field(
        None,
        description="Second moment of area about the section's z axis [m^4] (in-plane bending "
        "of a planar beam) of a general section (required there, > 0); a rectangle ignores it.")
    torsion: float | None = Field(
        None,
        description="Torsion constant J [m^4] of a general section (required there, > 0; a "
        "spatial beam's twist); a rectangle ignores it.")


class MaterialConfig(_Strict):
    """Material: elastic moduli and density, optionally the yield strength.

    Young's modulus E [Pa], shear modulus G [Pa] or Poisson's ratio nu,
    density [kg/m^3]; optionally the yield strength [Pa], the limit on the
    bending stress a run reports (:mod:`coopctl.model.model_range`).
    """

    E: float = Field(description="Young's modulus [Pa], > 0.")
    density: float = Field(description="Density [kg/m^3], > 0.")
    G: float | None = Field(
        None,
        description="Shear modulus [Pa] (a spatial beam's torsion; a planar beam does not use "
        "it); None: G = E / (2 (1 + nu)) from ``nu``.")
    nu: float | None = Field(
        None,
        description="Poisson's ratio, in (-1, 0.5), used when ``G`` is None; None with no G: "
        "a spatial beam is refused, a planar one takes 0.3.")
    yield_strength: float | None = Field(
        None, gt=0.0,
        description="Yield strength [Pa]: the limit on the bending stress a run and "
        "``coopctl describe`` report (a warning beyond it); None: no limit.")


class ModesConfig(_Strict):
    """Modal reduction: basis, number N of elastic coordinates, rigid-mode threshold."""

    basis: Literal["free_free", "craig_bampton"] = Field(
        "free_free",
        description="``free_free``: the N lowest elastic free-free modes (the paper's); "
        "``craig_bampton``: the grasp nodes' DOFs as interface, static constraint modes plus "
        "fixed-interface modes, orthogonalised (N >= interface DOFs - d).")
    count: int | None = Field(
        None,
        description="N, the number of elastic coordinates kept; required for a beam or an FE "
        "file; None for an articulated object: all of them (its DOFs less d).")
    zero_ratio: float = Field(
        1e-5, gt=0.0, lt=1.0,
        description="Rigid-mode threshold: a mode below ``zero_ratio`` times the mesh's highest "
        "frequency is rigid; the body must have exactly d of them.")


class DampingConfig(_Strict):
    """Modal damping: a ratio (one, or one per mode) or Rayleigh (alpha [1/s], beta [s])."""

    ratio: float | list[float] | None = Field(
        None,
        description="Damping ratio zeta, modal damping 2 zeta omega: one number for every mode "
        "or N values (one per mode), >= 0; None: ``rayleigh``. Give exactly one of the two.")
    rayleigh: Annotated[list[float], Field(min_length=2, max_length=2)] | None = Field(
        None,
        description="[alpha [1/s], beta [s]] of alpha M + beta K (modal damping alpha + beta "
        "omega^2), >= 0; None: ``ratio``.")


class BeamObjectConfig(_Strict):
    """A straight Euler-Bernoulli beam along R_p's x axis, centred on R_p."""

    type: Literal["beam"] = Field(description="Object kind: a beam meshed by coopctl.")
    length: float = Field(
        description="Length of the beam [m], along R_p's x axis, centred on R_p's origin.")
    section: SectionConfig = Field(description="The beam's cross-section.")
    material: MaterialConfig = Field(description="The beam's material.")
    elements: int = Field(
        description="Number of equal elements (elements + 1 nodes, the first at x = -length/2; "
        "3 DOFs a node planar, 6 spatial); at least 1, at most 6000 DOFs in all.")
    modes: ModesConfig = Field(description="The beam's modal reduction (``count`` required).")
    damping: DampingConfig | None = Field(
        None, description="The beam's modal damping; None: undamped.")
    evaluation: Literal["fast", "projection"] = Field(
        "fast",
        description="How the body's inertia terms are evaluated: ``fast`` (inertia invariants, "
        "cost independent of the mesh) or ``projection`` (the B^T M_FE B oracle); they agree "
        "to round-off.")


class FEFileObjectConfig(_Strict):
    """An FE model exported to .npz (arrays M, K, nodes), path relative to the config."""

    type: Literal["fe_file"] = Field(description="Object kind: an FE model from a file.")
    path: str = Field(
        description="Path of the ``.npz`` file, relative to the config file's folder: arrays "
        "``M`` and ``K`` (n_dof x n_dof) and ``nodes`` (n_nodes x 3, R_p, m); 3 DOFs a node "
        "for a planar system, 6 for a spatial one.")
    modes: ModesConfig = Field(description="The model's modal reduction (``count`` required).")
    damping: DampingConfig | None = Field(
        None, description="The model's modal damping; None: undamped.")
    evaluation: Literal["fast", "projection"] = Field(
        "fast",
        description="How the body's inertia terms are evaluated: ``fast`` (inertia invariants) "
        "or ``projection`` (the B^T M_FE B oracle); they agree to round-off.")


class PartConfig(_Strict):
    """A rigid part of an articulated object.

    ``node`` is its attachment point (default its centre of mass).
    """

    name: str = Field(description="Name of the part, as ``joints.<i>.parts`` names it.")
    mass: float = Field(description="Mass of the part [kg], > 0.")
    com: Vec3 = Field(description="Centre of mass in R_p at rest [m], (x, y, z).")
    inertia: float | list[Vec3] = Field(
        description="Inertia about the centre of mass [kg m^2]: a number I_zz (the tensor "
        "I_zz times identity) or the 3x3 tensor in R_p axes.")
    node: Vec3 | None = Field(
        None,
        description="Attachment point in R_p [m], (x, y, z): the part's node of the model, "
        "where a grasp on the part sits; None: the centre of mass ``com``.")


class JointConfig(_Strict):
    """A compliant joint between two parts.

    Stiffness (and damping) per direction, (x, y, rz) planar or
    (x, y, z, rx, ry, rz) spatial, R_p axes.
    """

    parts: Annotated[list[str], Field(min_length=2, max_length=2)] = Field(
        description="Names of the two different parts it joins (``parts.<i>.name``).")
    position: Vec3 = Field(description="Joint point in R_p [m], (x, y, z).")
    stiffness: list[float] = Field(
        description="Stiffness per direction, R_p axes, each > 0 [N/m, N m/rad]: 3 values "
        "(kx, ky, krz) planar or 6 (kx, ky, kz, krx, kry, krz) spatial.")
    damping: list[float] | None = Field(
        None,
        description="Damping per direction [N s/m, N m s/rad], laid out as ``stiffness``; "
        "None: undamped.")


class ArticulatedObjectConfig(_Strict):
    """Rigid parts joined by compliant joints."""

    type: Literal["articulated"] = Field(
        description="Object kind: rigid parts joined by compliant joints.")
    parts: list[PartConfig] = Field(description="The rigid parts, at least two.")
    joints: list[JointConfig] = Field(description="The compliant joints between the parts.")
    modes: ModesConfig = Field(
        ModesConfig(),
        description="Modal reduction of the parts' relative motion (default: free-free, all "
        "elastic coordinates).")
    damping: DampingConfig | None = Field(
        None,
        description="Modal damping; None: the joints' own ``damping`` projected on the modes "
        "(undamped if no joint gives one).")
    evaluation: Literal["fast", "projection"] = Field(
        "fast",
        description="How the body's inertia terms are evaluated: ``fast`` (inertia invariants) "
        "or ``projection`` (the B^T M_FE B oracle); they agree to round-off.")


ObjectConfig = Annotated[
    RigidObjectConfig | BeamObjectConfig | FEFileObjectConfig | ArticulatedObjectConfig,
    Field(discriminator="type"),
]


class GraspConfig(_Strict):
    """The grasp of one arm: type, point and orientation on the object."""

    arm: str = Field(
        description="Name of the arm that holds the object here (``arms.<i>.name``); one grasp "
        "per arm.")
    type: str | list[str] = Field(
        description="Wrench components the grasp transmits, as grasp-frame directions: "
        "``weld`` (all six), ``planar`` (tx, ty, rz), ``point`` (tx, ty, tz), one direction "
        "(``tx``, ``ty``, ``tz``, ``rx``, ``ry``, ``rz``) or a list of them.")
    position: Vec3 = Field(
        description="Grasp point in R_p at rest [m], (x, y, z); on a deformable object, an FE "
        "node.")
    rpy: Vec3 = Field(
        [0.0, 0.0, 0.0],
        description="Orientation of the grasp frame in R_p: roll, pitch, yaw [rad], composed "
        "Rz Ry Rx.")
    load_share: float | None = Field(
        None,
        description="Share mu_i of the object's motion wrench this grasp carries (non-squeezing "
        "split), > 0, summing to 1; for every grasp or none; None: equal shares.")

    @field_validator("type")
    @classmethod
    def _known(cls, v: str | list[str]) -> str | list[str]:
        grasp_directions(v if isinstance(v, str) else tuple(v))
        return v


class NominalConfig(_Strict):
    """Nominal pose of R_p: (x, y, theta) planar, or position + rpy spatial."""

    pose: list[float] | None = Field(
        None,
        description="Planar system (required): (x [m], y [m], theta [rad]) of R_p in the world "
        "frame; None for a spatial system.")
    position: Vec3 | None = Field(
        None,
        description="Spatial system (required): position of R_p's origin in the world frame "
        "[m], (x, y, z); None for a planar system.")
    rpy: Vec3 = Field(
        [0.0, 0.0, 0.0],
        description="Spatial system: orientation of R_p in the world frame, roll, pitch, yaw "
        "[rad], composed Rz Ry Rx; a planar system ignores it.")


class LimitsConfig(_Strict):
    """Numerical limits of the model."""

    max_jacobian_condition: float = Field(
        1e6, gt=1.0,
        description="Largest 1-norm condition number of an arm's grasp Jacobian accepted at a "
        "state; beyond it the arm is singular there.")
    rank_tolerance: float = Field(
        1e-9, gt=0.0, lt=1.0,
        description="Rank threshold of W_s relative to its largest singular value: sets the "
        "object's class and the internal wrenches (null space of W_s).")


class ExciteConfig(_Strict):
    """Initial excitation of one elastic mode: its peak nodal displacement [m].

    ``shape: object``: the object's own modal coordinate ``mode`` (a free-free mode
    moves the grasp nodes, so the arms start displaced too); ``locked``: the
    ``mode``-th mode of the closed chain with every joint locked (the grasps stay
    where they are, the arms start at rest at their equilibrium joints).
    """

    mode: int = Field(
        1, ge=1,
        description="Which mode, from 1: the object's modal coordinate (``shape: object``) or "
        "the locked closed chain's mode, by ascending frequency (``shape: locked``).")
    deflection: float = Field(
        description="Peak nodal displacement [m]: the mode is scaled so that its largest "
        "elastic node translation has this size (a negative value flips it).")
    shape: Literal["object", "locked"] = Field(
        "object",
        description="``object``: the object's own modal coordinate; ``locked``: a mode of the "
        "closed chain with every joint locked (see the section's text).")


class InitialConfig(_Strict):
    """Initial state of the plant (defaults: nominal pose, at rest, static deflection)."""

    pose: list[float] | None = Field(
        None,
        description="Planar system: initial (x [m], y [m], theta [rad]) of R_p in the world "
        "frame; None: ``position`` if given, else the nominal pose.")
    position: Vec3 | None = Field(
        None,
        description="Spatial system: initial position of R_p's origin in the world frame [m], "
        "(x, y, z), with ``rpy``; None (and no ``pose``): the nominal pose.")
    rpy: Vec3 = Field(
        [0.0, 0.0, 0.0],
        description="Initial orientation of R_p with ``position``: roll, pitch, yaw [rad], "
        "composed Rz Ry Rx; unused without ``position``.")
    twist: list[float] | None = Field(
        None,
        description="Initial twist of R_p [m/s, rad/s]: d values [v; w], world axes; None: at "
        "rest.")
    q_e: list[float] | None = Field(
        None,
        description="N elastic coordinates [sqrt(kg) m] (mass-normalised) added to the static "
        "deflection (to zero with ``equilibrium: false``); None: none.")
    qd_e: list[float] | None = Field(
        None,
        description="Initial elastic velocities [sqrt(kg) m/s], N values; None: zero.")
    equilibrium: bool = Field(
        True,
        description="True: start at the static deflection of the static equilibrium at the "
        "initial pose; false: from zero deflection.")
    excite: ExciteConfig | None = Field(
        None, description="Excitation of one elastic mode added on top; None: none.")


class MismatchConfig(_Strict):
    """How the plant differs from the model: scale factors, mode count, grasp offsets [m]."""

    mass_scale: float = Field(
        1.0, gt=0.0,
        description="Factor on the plant's rigid mass and inertia, beam density, part masses "
        "and inertias; must be 1 for an FE file.")
    stiffness_scale: float = Field(
        1.0, gt=0.0,
        description="Factor on the plant's beam E (and G) and joint stiffnesses; must be 1 for "
        "an FE file.")
    damping_scale: float = Field(
        1.0, ge=0.0,
        description="Factor on the plant's modal damping ratios, Rayleigh coefficients and "
        "joint damping (0: undamped).")
    modes: int | None = Field(
        None, ge=1,
        description="The plant's elastic coordinate count N, in place of "
        "``object.modes.count``; None: the object's; a rigid object ignores it.")
    grasp_offsets: list[Vec3] | None = Field(
        None,
        description="Offset [m] (x, y, z), R_p axes, added to each grasp's ``position``, one "
        "per grasp in ``grasps`` order (on an FE object it must land on a node); None: none.")


class PushConfig(_Strict):
    """An external wrench at R_p's origin, world axes (d values) [N, N m]."""

    # Every field required, as in Push (``wrench`` a list here, an array there).
    wrench: list[float] = Field(
        description="The wrench [N, N m], d values in task coordinates: (fx, fy, mz) planar or "
        "(fx, fy, fz, mx, my, mz) spatial, at R_p's origin, world axes.")
    start: float = Field(ge=0.0, description="When the push starts [s].")
    duration: float = Field(
        gt=0.0, description="How long it acts [s]: while start <= t < start + duration.")


class SensingConfig(_Strict):
    """Delay [s] and noise standard deviations of what the controller sees."""

    delay: float = Field(
        Sensing.delay, ge=0.0,
        description="Measurement delay [s]: the controller sees the latest plant state at "
        "least this old (whole plant steps).")
    pose_noise: float = Field(
        Sensing.pose_noise, ge=0.0,
        description="Standard deviation of the white noise on each component of the measured "
        "pose of R_p [m or rad] (spatial: position, and a rotation in world axes).")
    twist_noise: float = Field(
        Sensing.twist_noise, ge=0.0,
        description="Standard deviation of the white noise on each component of the measured "
        "twist [m/s or rad/s].")
    q_e_noise: float = Field(
        Sensing.q_e_noise, ge=0.0,
        description="Standard deviation of the white noise added to each measured elastic "
        "coordinate, in q_e's units [sqrt(kg) m].")
    qd_e_noise: float = Field(
        Sensing.qd_e_noise, ge=0.0,
        description="Standard deviation of the white noise added to each measured elastic "
        "velocity, in qd_e's units [sqrt(kg) m/s].")


class PlantConfig(_Strict):
    """The simulated plant: step, initial state, mismatch, disturbances, sensing.

    In a closed-loop run the plant takes ``period / dt`` steps of ``dt`` [s] per
    control period (the torque held over them); ``dt`` must divide the period.
    """

    dt: float = Field(
        1e-3, gt=0.0,
        description="The plant's time step [s] (implicit midpoint); it must divide the control "
        "period 1 / ``controller.rate``.")
    initial: InitialConfig = Field(InitialConfig(), description="Where the plant starts.")
    mismatch: MismatchConfig = Field(
        MismatchConfig(),
        description="The plant's model error: the controller keeps the config's own model.")
    pushes: list[PushConfig] = Field(
        [], description="External wrenches on the object, each for a while; default none.")
    torque_noise: float = Field(
        0.0, ge=0.0,
        description="Standard deviation of the white noise added to every joint torque [N m] "
        "(N for a prismatic joint); 0: none.")
    sensing: SensingConfig = Field(
        SensingConfig(),
        description="What the controller is given of the plant's state (default: the true "
        "state).")
    seed: int = Field(
        0,
        description="Seed of the torque and sensing noise: equal seeds give bit-identical "
        "runs.")
    energy_bound: float = Field(
        1e3, gt=0.0,
        description="Bound of the divergence check [J]: the run stops as diverged when the "
        "energy exceeds its initial value plus the work put in, less the dissipation, by more "
        "than this.")


class DistributionConfig(_Strict):
    """The torque-distribution QP: weights, limits [N m, N or N m] and solver."""

    # Defaults from DistributionSettings.  Differs by design: ``tau_limit`` is
    # config-only (the builder turns it into tau_min/tau_max); DistributionSettings'
    # ``tolerance`` has no key (its default holds) and its ``period`` is 1 /
    # ``controller.rate``; the vectors are lists here, arrays (a or c values) there.
    solver: Literal["proxqp", "osqp"] = Field(
        DistributionSettings.solver,  # type: ignore[arg-type]
        description="QP backend: ``proxqp`` (ProxSuite's dense ProxQP) or ``osqp``, one "
        "persistent warm-started solver stopped at the caps; the loop refuses any other.")
    w_internal: float = Field(
        DistributionSettings.w_internal,
        description="Weight of the squared internal-wrench error (internal wrench minus "
        "``internal_demand``, named basis) in the QP cost, >= 0.")
    w_effort: float = Field(
        DistributionSettings.w_effort,
        description="Weight of the squared torques in the QP cost, >= 0; ``w_effort + w_rate`` "
        "must be > 0.")
    w_rate: float = Field(
        DistributionSettings.w_rate,
        description="Weight of the squared torque change from the previous tick in the QP "
        "cost, >= 0.")
    w_motion_slack: float = Field(
        DistributionSettings.w_motion_slack,
        description="Weight of the squared motion error once the motion equality, infeasible "
        "within the limits, is relaxed into the cost (status ``relaxed``), >= 0.")
    tau_limit: float | list[float] | None = Field(
        None,
        description="Symmetric torque limits [N m] (N for a prismatic joint), -tau_limit <= "
        "tau <= tau_limit: one number for every actuated joint or a values, >= 0; not with "
        "``tau_min``/``tau_max``; None: those (unbounded where they are None).")
    tau_min: list[float] | None = Field(
        _plain(DistributionSettings.tau_min),
        description="Lower torque limits [N m] (N for a prismatic joint), one per actuated "
        "joint (a values); None: unbounded below.")
    tau_max: list[float] | None = Field(
        _plain(DistributionSettings.tau_max),
        description="Upper torque limits [N m] (N for a prismatic joint), one per actuated "
        "joint (a values); None: unbounded above.")
    wrench_min: list[float] | None = Field(
        _plain(DistributionSettings.wrench_min),
        description="Lower bound of each grasp-wrench component (arm on object, world axes, "
        "about its grasp point) [N or N m], c values; None: unbounded.")
    wrench_max: list[float] | None = Field(
        _plain(DistributionSettings.wrench_max),
        description="Upper bound of each grasp-wrench component [N or N m], c values; None: "
        "unbounded.")
    rate_limit: float | list[float] | None = Field(
        _plain(DistributionSettings.rate_limit),
        description="Torque-rate limit [N m/s], one number or a values, > 0: over a control "
        "period the torque moves at most rate_limit times the period; None: none.")
    friction: float | None = Field(
        DistributionSettings.friction,
        description="Coulomb coefficient of grasps held by friction (planar and point "
        "grasps): a linearised cone about the grasp frame's x axis (the normal, into the "
        "object), > 0; None: no friction cone.")
    min_normal: float = Field(
        DistributionSettings.min_normal,
        description="Smallest normal force of a friction grasp [N], >= 0; used with "
        "``friction``.")
    max_iter: int = Field(
        DistributionSettings.max_iter, ge=1,
        description="Iteration cap of one QP solve: OSQP's ADMM iterations, ProxQP's outer "
        "ones (at most 200 inner ones each).")
    time_limit: float | None = Field(
        DistributionSettings.time_limit, gt=0.0,
        description="CPU-time cap of one tick's QP solves [s], the motion-constrained and "
        "relaxed attempts together; None: one control period.")


class GainsConfig(_Strict):
    """Object-space PD gains [1/s^2, 1/s] and the elastic task's gains."""

    # Defaults from Gains.  ``kp``, ``kd``, ``joint_kp``, ``joint_kd``: a number or a list
    # here, broadcast by the builder to an array (d or a values) there.
    kp: float | list[float] = Field(
        _plain(Gains.kp),
        description="Rigid and articulated classes: proportional gain on the pose error "
        "[1/s^2], one number or d values (one per task direction).")
    kd: float | list[float] = Field(
        _plain(Gains.kd),
        description="Rigid and articulated classes: derivative gain on the twist error [1/s], "
        "one number or d values.")
    elastic_kp: float = Field(
        Gains.elastic_kp,
        description="Articulated class: proportional gain of the elastic task qdd_e* = "
        "-kp_e q_e - kd_e qd_e - ki_e int q_e [1/s^2].")
    elastic_kd: float = Field(
        Gains.elastic_kd,
        description="Articulated class: derivative gain of the elastic task [1/s].")
    elastic_ki: float = Field(
        Gains.elastic_ki,
        description="Articulated class: integral gain of the elastic task [1/s^3], removes the "
        "deflection a model error leaves; below ``elastic_kp * elastic_kd``.")
    joint_kp: float | list[float] = Field(
        _plain(Gains.joint_kp),
        description="Flexible class: proportional gain of the joint PD [N m/rad], one number "
        "or a values (one per actuated joint).")
    joint_kd: float | list[float] = Field(
        _plain(Gains.joint_kd),
        description="Flexible class: derivative gain of the joint PD [N m s/rad], one number "
        "or a values.")


class LQRConfig(_Strict):
    """The elastic LQR of the flexible class.

    See :func:`coopctl.control.lqr.design_discrete_lqr`: weights on the pose
    error [1/m^2], the twist [s^2/m^2], the elastic energy of the weighted
    ``modes`` (indices from 0; default all), the torque [1/(N m)^2] and its
    increment per tick; re-designed when the reference moves
    ``redesign_distance`` [m or rad] from the last design pose.
    """

    pose_weight: float = Field(
        LQRSettings.pose_weight, ge=0.0,
        description="Weight on the pose error [1/m^2, 1/rad^2 on angles].")
    velocity_weight: float = Field(
        LQRSettings.velocity_weight, ge=0.0,
        description="Weight on the twist [s^2/m^2, s^2/rad^2 on angular rates].")
    elastic_weight: float = Field(
        LQRSettings.elastic_weight, ge=0.0,
        description="Weight on the elastic energy of the weighted ``modes`` [1/J].")
    torque_weight: float = Field(
        LQRSettings.torque_weight, gt=0.0, description="Weight on the torque [1/(N m)^2].")
    rate_weight: float = Field(
        LQRSettings.rate_weight, ge=0.0,
        description="Weight on the torque's increment per tick [1/(N m)^2]; > 0 makes the "
        "increment the input, so the feedback rolls off at high frequency.")
    modes: list[int] | None = Field(
        LQRSettings.modes,
        description="Indices (from 0) of the controller's elastic coordinates whose energy is "
        "weighted; None: all.")
    redesign_distance: float = Field(
        LQRSettings.redesign_distance, gt=0.0,
        description="Re-design (static equilibrium and LQR) when a component of the "
        "reference's pose error from the design pose exceeds this [m or rad].")
    integral_weight: float = Field(
        LQRSettings.integral_weight, ge=0.0,
        description="Weight on the pose error's integral [1/(m^2 s^2)]; 0: no integral.")


class ControllerConfig(_Strict):
    """The controller: rate [Hz], gains, QP and internal-wrench demand (named basis).

    For a flexible object, its own modal basis (``modes``, default the
    object's) and the elastic LQR (``lqr``, none: joint PD hold only).
    """

    rate: float = Field(
        1000.0, gt=0.0,
        description="Control rate [Hz]; the period 1 / rate is a whole number of ``plant.dt`` "
        "steps and ``run.duration`` a whole number of periods.")
    gains: GainsConfig = Field(GainsConfig(), description="The feedback gains.")
    distribution: DistributionConfig = Field(
        DistributionConfig(),
        description="How the rigid class shares the torques (the QP).")
    internal_demand: list[float] = Field(
        [],
        description="Rigid class: the demanded internal wrench, k values in the order of the "
        "named basis (two full grasps: squeeze, shear [N], bending, torsion [N m]; other grasp "
        "sets: squeeze_i_j [N], then internal_k); empty: zero. Other classes leave it empty.")
    modes: ModesConfig | None = Field(
        None,
        description="The modal basis of the controller's model; None: the object's "
        "``object.modes`` (a rigid object has none).")
    lqr: LQRConfig | None = Field(
        None,
        description="Flexible class: the elastic LQR; None: the joint PD hold alone.")


class ReferenceConfig(_Strict):
    """The object's reference: ``hold``, ``minimum_jerk`` to ``goal`` or ``periodic``.

    ``goal`` holds offsets from the nominal pose, in task coordinates [m, rad];
    ``periodic`` moves about the nominal pose.
    """

    type: Literal["hold", "minimum_jerk", "periodic"] = Field(
        "hold",
        description="``hold``: stay at the nominal pose; ``minimum_jerk``: from it to ``goal`` "
        "from ``start`` in ``duration``; ``periodic``: it plus ``amplitude`` sin(2 pi "
        "``frequency`` t).")
    goal: list[float] | None = Field(
        None,
        description="``minimum_jerk`` (required): offsets from the nominal pose, d values in "
        "task coordinates [m, rad] (spatial: a rotation vector in world axes).")
    start: float = Field(
        0.0, ge=0.0, description="``minimum_jerk``: when the motion starts [s].")
    duration: float = Field(1.0, gt=0.0, description="``minimum_jerk``: its duration [s].")
    amplitude: list[float] | None = Field(
        None,
        description="``periodic`` (required): amplitude, d values in task coordinates [m, rad] "
        "(spatial rotations about a fixed world axis).")
    frequency: float = Field(1.0, gt=0.0, description="``periodic``: frequency [Hz].")


class RunConfig(_Strict):
    """How long the closed loop runs [s]."""

    duration: float = Field(
        1.0, gt=0.0,
        description="Simulated time of a closed-loop run [s], a whole number of control "
        "periods.")


class SystemConfig(_Strict):
    """Top-level system configuration."""

    name: str = Field(
        description="Name of the system, shown by ``coopctl describe``, in a run's recording "
        "and on the validation plots.")
    task: Literal["planar", "spatial"] = Field(
        description="``planar`` (d = 3: x, y and the rotation about z, motion in the world x-y "
        "plane) or ``spatial`` (d = 6).")
    gravity: Vec3 = Field(
        [0.0, 0.0, -9.81],
        description="Gravity acceleration in world axes [m/s^2], (x, y, z); a planar cell "
        "moves in x-y, so gravity along z does no work.")
    arms: list[ArmConfig] = Field(
        min_length=1, description="The arms, at least one, with unique names.")
    object: ObjectConfig = Field(description="The held object, of the kind its ``type`` names.")
    grasps: list[GraspConfig] = Field(
        description="One per arm, in any order (each names its arm).")
    nominal: NominalConfig = Field(
        description="The object's nominal pose: the default initial state and the centre of "
        "every reference.")
    limits: LimitsConfig = Field(
        LimitsConfig(), description="Thresholds of the singularity and rank tests.")
    plant: PlantConfig = Field(
        PlantConfig(), description="What a closed-loop run and ``coopctl validate`` simulate.")
    controller: ControllerConfig = Field(
        ControllerConfig(), description="What drives the arms in a closed-loop run.")
    reference: ReferenceConfig = Field(
        ReferenceConfig(), description="What the object follows in a closed-loop run.")
    run: RunConfig = Field(RunConfig(), description="Settings of a closed-loop run.")
