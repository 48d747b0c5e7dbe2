"""The plant sections of the config schema: initial state, mismatch, pushes, sensing, sensors."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, StrictInt

from coopctl.config.schema.base import StrictSection, Vec3, number_default, prose
from coopctl.sim.sensor_specs import (
    STRAIN_NOISE,
    STRAIN_RESOLUTION,
    EncoderSpec,
    ForceTorqueSpec,
    JointTorqueSpec,
    StrainGaugeSpec,
)
from coopctl.sim.signals import Sensing


class ExciteConfig(StrictSection):
    """Initial excitation of one elastic mode: its peak nodal displacement [m].

    ``shape: object``: the object's own modal coordinate ``mode`` (a free-free mode
    moves the grasp nodes, so the arms start displaced too); ``locked``: the
    ``mode``-th mode of the closed chain with every joint locked (the grasps stay
    where they are, the arms start at rest at their equilibrium joints).
    """

    mode: int = Field(1, ge=1, description=prose("""
        Which mode, from 1: the object's modal coordinate (``shape: object``) or the locked closed
        chain's mode, by ascending frequency (``shape: locked``)."""))
    deflection: float = Field(description=prose("""
        Peak nodal displacement [m]: the mode is scaled so that its largest elastic node translation
        has this size (a negative value flips it)."""))
    shape: Literal["object", "locked"] = Field("object", description=prose("""
        ``object``: the object's own modal coordinate; ``locked``: a mode of the closed chain with
        every joint locked (see the section's text)."""))


class InitialConfig(StrictSection):
    """Initial state of the plant (defaults: nominal pose, at rest, static deflection)."""

    pose: list[float] | None = Field(None, description=prose("""
        Planar system: initial (x [m], y [m], theta [rad]) of R_p in the world frame; None:
        ``position`` if given, else the nominal pose."""))
    position: Vec3 | None = Field(None, description=prose("""
        Spatial system: initial position of R_p's origin in the world frame [m], (x, y, z), with
        ``rpy``; None (and no ``pose``): the nominal pose."""))
    rpy: Vec3 = Field([0.0, 0.0, 0.0], description=prose("""
        Initial orientation of R_p with ``position``: roll, pitch, yaw [rad], composed Rz Ry Rx;
        unused without ``position``."""))
    twist: list[float] | None = Field(None, description=prose("""
        Initial twist of R_p [m/s, rad/s]: d values [v; w], world axes; None: at rest."""))
    q_e: list[float] | None = Field(None, description=prose("""
        N elastic coordinates [sqrt(kg) m] (mass-normalised) added to the static deflection (to zero
        with ``equilibrium: false``); None: none."""))
    qd_e: list[float] | None = Field(None, description=prose("""
        Initial elastic velocities [sqrt(kg) m/s], N values; None: zero."""))
    equilibrium: bool = Field(True, description=prose("""
        True: start at the static deflection of the static equilibrium at the initial pose; false:
        from zero deflection."""))
    excite: ExciteConfig | None = Field(None, description=prose("""
        Excitation of one elastic mode added on top; None: none."""))


class MismatchConfig(StrictSection):
    """How the plant differs from the model: scale factors, mode count, grasp offsets [m]."""

    mass_scale: float = Field(1.0, gt=0.0, description=prose("""
        Factor on the plant's rigid mass and inertia, beam density, part masses and inertias; must
        be 1 for an FE file."""))
    stiffness_scale: float = Field(1.0, gt=0.0, description=prose("""
        Factor on the plant's beam E (and G) and joint stiffnesses; must be 1 for an FE file."""))
    damping_scale: float = Field(1.0, ge=0.0, description=prose("""
        Factor on the plant's modal damping ratios, Rayleigh coefficients and joint damping (0:
        undamped)."""))
    modes: int | None = Field(None, ge=1, description=prose("""
        The plant's elastic coordinate count N, in place of ``object.modes.count``; None: the
        object's; a rigid object ignores it."""))
    grasp_offsets: list[Vec3] | None = Field(None, description=prose("""
        Offset [m] (x, y, z), R_p axes, added to each grasp's ``position``, one per grasp in
        ``grasps`` order (on an FE object it must land on a node); None: none."""))


class PushConfig(StrictSection):
    """An external wrench at R_p's origin, world axes (d values) [N, N m]."""

    # Every field required, as in Push (``wrench`` a list here, an array there).
    wrench: list[float] = Field(description=prose("""
        The wrench [N, N m], d values in task coordinates: (fx, fy, mz) planar or (fx, fy, fz, mx,
        my, mz) spatial, at R_p's origin, world axes."""))
    start: float = Field(ge=0.0, description="When the push starts [s].")
    duration: float = Field(gt=0.0, description=prose("""
        How long it acts [s]: while start <= t < start + duration."""))


class SensingConfig(StrictSection):
    """Delay [s] and noise standard deviations of what the controller sees."""

    delay: float = Field(Sensing.delay, ge=0.0, description=prose("""
        Measurement delay [s]: the controller sees the latest plant state at least this old (whole
        plant steps)."""))
    pose_noise: float = Field(Sensing.pose_noise, ge=0.0, description=prose("""
        Standard deviation of the white noise on each component of the measured pose of R_p [m or
        rad] (spatial: position, and a rotation in world axes)."""))
    twist_noise: float = Field(Sensing.twist_noise, ge=0.0, description=prose("""
        Standard deviation of the white noise on each component of the measured twist [m/s or
        rad/s]."""))
    q_e_noise: float = Field(Sensing.q_e_noise, ge=0.0, description=prose("""
        Standard deviation of the white noise added to each measured elastic coordinate, in q_e's
        units [sqrt(kg) m]."""))
    qd_e_noise: float = Field(Sensing.qd_e_noise, ge=0.0, description=prose("""
        Standard deviation of the white noise added to each measured elastic velocity, in qd_e's
        units [sqrt(kg) m/s]."""))


class EncodersConfig(StrictSection):
    """The arms' joint encoders: one on every joint (passive ones included) but those ``off``.

    Defaults: a 20-bit single-turn absolute encoder (Yaskawa Sigma-7 SGD7S manual, Fig. 128:
    the SGMCS direct-drive servomotors' "20-bit single-turn absolute encoder", 1,048,576 pulses
    per revolution), read 1 ms late at 1 kHz (typical of a fieldbus servo loop, unconfirmed).
    """

    resolution: float = Field(EncoderSpec.resolution, ge=0.0, description=prose("""
        One count [rad, m for a prismatic joint]: readings are rounded to multiples of it; 0: no
        quantisation.  Default 2 pi / 2^20 = 5.99e-6 rad (20 bits per revolution)."""))
    noise: float = Field(EncoderSpec.noise, ge=0.0, description=prose("""
        Standard deviation of the white noise on each reading [rad or m]; default 0 (a digital
        absolute encoder's error is its count)."""))
    bias: float = Field(EncoderSpec.bias, description=prose("""
        Offset added to every reading [rad or m]; default 0 (a calibrated zero)."""))
    delay: float = Field(EncoderSpec.delay, ge=0.0, description=prose("""
        Time from a sample to its reading [s]: a reading is the latest sample at least this
        old."""))
    rate: float = Field(EncoderSpec.rate, gt=0.0, description=prose("""
        Sample rate [Hz]: samples at multiples of 1 / rate from t = 0."""))
    off: dict[str, list[int]] = Field({}, description=prose("""
        Encoders switched off: arm name -> the indices of its joints, from 0 in the arm's joint
        order (they read NaN; an arm with every joint off reads none).  Default: none off."""))


class ForceTorqueConfig(StrictSection):
    """A six-axis wrist force/torque sensor at each grasp listed in ``grasps``.

    Defaults: an ATI Delta with the SI-330-30 calibration (Fx, Fy +-330 N, Tx, Ty, Tz +-30 N m):
    resolution 1/16 N and 0.00375 N m (ATI F/T transducer manual, section 5.14, as quoted for an
    SI-330-30 unit), force noise 0.044 N (measured on that unit, unfiltered, Net F/T at 7 kHz),
    1 kHz (a Net F/T output rate, 7000 / 7); the torque noise and the 1 ms delay are unconfirmed
    (see :mod:`coopctl.sim.sensor_specs`).  Readings are in the sensor's frame (the arm's grasp
    frame), about the grasp point: the wrench the arm applies on the object.
    """

    force_noise: float = Field(ForceTorqueSpec.force_noise, ge=0.0, description=prose("""
        Standard deviation of the white noise on each force component [N]; default 0.044 N."""))
    torque_noise: float = Field(ForceTorqueSpec.torque_noise, ge=0.0, description=prose("""
        Standard deviation of the white noise on each torque component [N m]; default 0.00264 N m
        (the force noise times the resolution ratio 0.00375 / 0.0625, unconfirmed)."""))
    force_resolution: float = Field(ForceTorqueSpec.force_resolution, ge=0.0,
                                    description=prose("""
        One count of a force component [N]; 0: no quantisation.  Default 1/16 N."""))
    torque_resolution: float = Field(ForceTorqueSpec.torque_resolution, ge=0.0,
                                     description=prose("""
        One count of a torque component [N m]; 0: no quantisation.  Default 0.00375 N m."""))
    bias: float | list[float] = Field(number_default(ForceTorqueSpec.bias), description=prose("""
        Offset added to each component of the reading, sensor frame [N, N m]: one number, or one
        per component, planar (fx, fy, mz) or spatial (fx, fy, fz, mx, my, mz); default 0 (the
        sensor tared at the start)."""))
    delay: float = Field(ForceTorqueSpec.delay, ge=0.0, description=prose("""
        Time from a sample to its reading [s]."""))
    rate: float = Field(ForceTorqueSpec.rate, gt=0.0, description=prose("""
        Sample rate [Hz]: samples at multiples of 1 / rate from t = 0."""))
    grasps: list[str] | Literal["all"] = Field("all", description=prose("""
        The grasps with a sensor, by their arm's name, or ``all``."""))


class JointTorqueConfig(StrictSection):
    """Joint torque sensors on every actuated joint.

    Defaults typical of a strain-gauge joint torque sensor (unconfirmed).
    """

    noise: float = Field(JointTorqueSpec.noise, ge=0.0, description=prose("""
        Standard deviation of the white noise on each reading [N m, N prismatic]."""))
    resolution: float = Field(JointTorqueSpec.resolution, ge=0.0, description=prose("""
        One count [N m]; 0: no quantisation."""))
    delay: float = Field(JointTorqueSpec.delay, ge=0.0, description=prose("""
        Time from a sample to its reading [s]."""))
    rate: float = Field(JointTorqueSpec.rate, gt=0.0, description=prose("""
        Sample rate [Hz]."""))


class StrainGaugesConfig(StrictSection):
    """Strain gauges on a beam object's top fibre (+c_y along R_p's y), at FE nodes.

    Each reads the fibre's axial strain at its node: the bending about z and the axial
    stretch, ``du/dx - c_y d^2v/dx^2`` [m/m] (at an interior node the two adjacent
    elements' average).  Give the nodes by index (``nodes``) or by position
    (``points``), not both.  Defaults: a foil gauge (gauge factor about 2, e.g. HBK LY
    series, Micro-Measurements CEA) in a quarter bridge on a 24-bit bridge input: noise
    1e-6 (1 microstrain, chosen as typical: no data sheet figure was found to cite;
    :mod:`coopctl.sim.sensor_specs` gives the reasoning), resolution 6e-9 (24 bits over
    +-25 mV/V), 1 ms late at 1 kHz (the encoders' figures, which the observer needs).
    """

    nodes: list[StrictInt] | None = Field(None, description=prose("""
        The gauges' FE node indices, from 0 (node 0 at the beam's -x end, ``object.elements`` + 1
        nodes), distinct; the readings come in this order."""))
    points: list[Vec3] | None = Field(None, description=prose("""
        The gauges' positions in R_p [m], (x, y, z) each, every one at a node of the FE mesh (the
        beam's centre line), in place of ``nodes``."""))
    noise: float = Field(STRAIN_NOISE, ge=0.0, description=prose("""
        Standard deviation of the white noise on each reading [m/m]; default 1e-6 (1 microstrain,
        chosen as typical)."""))
    bias: float = Field(StrainGaugeSpec.bias, description=prose("""
        Offset added to every reading [m/m]; default 0 (the bridge reads zero on the beam free of
        stress)."""))
    resolution: float = Field(STRAIN_RESOLUTION, ge=0.0, description=prose("""
        One count [m/m]; 0: no quantisation.  Default 5.96e-9: a 24-bit converter over +-25 mV/V
        in a quarter bridge of gauge factor 2."""))
    delay: float = Field(StrainGaugeSpec.delay, ge=0.0, description=prose("""
        Time from a sample to its reading [s]; the observer needs the encoders' delay."""))
    rate: float = Field(StrainGaugeSpec.rate, gt=0.0, description=prose("""
        Sample rate [Hz]; the observer needs the encoders' rate."""))


class SensorsConfig(StrictSection):
    """What the controller reads: a cell's sensors, or the plant's own state (``oracle``).

    ``set: cell`` (default): the encoders, the wrist force/torque sensors and any joint torque
    sensors below, and no plant state (``plant.sensing`` must stay at its defaults).  ``set:
    oracle``: the plant's state with ``plant.sensing``'s delay and noise, and perfect encoders
    and wrist sensors as late as it (the sections below are then not given).
    """

    set: Literal["cell", "oracle"] = Field("cell", description=prose("""
        ``cell`` (default): what a real cell reads; ``oracle``: the plant's own state, for
        comparison studies (labelled so in every run's metrics)."""))
    encoders: EncodersConfig = Field(EncodersConfig(), description="The joint encoders.")
    force_torque: ForceTorqueConfig | None = Field(ForceTorqueConfig(), description=prose("""
        The wrist force/torque sensors; null: none."""))
    joint_torque: JointTorqueConfig | None = Field(None, description=prose("""
        Joint torque sensors; null (default): none."""))
    strain_gauges: StrainGaugesConfig | None = Field(None, description=prose("""
        Strain gauges at FE nodes of a beam object (the flexible class's observer reads them);
        null (default): none."""))


class PlantConfig(StrictSection):
    """The simulated plant: step, initial state, mismatch, disturbances, sensing.

    In a closed-loop run the plant takes ``period / dt`` steps of ``dt`` [s] per
    control period (the torque held over them); ``dt`` must divide the period.
    """

    dt: float = Field(1e-3, gt=0.0, description=prose("""
        The plant's time step [s] (implicit midpoint); it must divide the control period 1 /
        ``controller.rate``."""))
    initial: InitialConfig = Field(InitialConfig(), description="Where the plant starts.")
    mismatch: MismatchConfig = Field(MismatchConfig(), description=prose("""
        The plant's model error: the controller keeps the config's own model."""))
    pushes: list[PushConfig] = Field([], description=prose("""
        External wrenches on the object, each for a while; default none."""))
    torque_noise: float = Field(0.0, ge=0.0, description=prose("""
        Standard deviation of the white noise added to every joint torque [N m] (N for a prismatic
        joint); 0: none."""))
    sensing: SensingConfig = Field(SensingConfig(), description=prose("""
        What the controller is given of the plant's state (default: the true state)."""))
    sensors: SensorsConfig = Field(SensorsConfig(), description=prose("""
        The cell's sensors, what the controller reads (default: encoders on every joint and a
        wrist force/torque sensor at every grasp)."""))
    seed: int = Field(0, description=prose("""
        Seed of the torque and sensing noise: equal seeds give bit-identical runs."""))
    energy_bound: float = Field(1e3, gt=0.0, description=prose("""
        Bound of the divergence check [J]: the run stops as diverged when the energy exceeds its
        initial value plus the work put in, less the dissipation, by more than this."""))
