"""What a simulated cell's sensors are: their specifications and the sets of them.

A cell reads its arms' joint encoders and a wrist force/torque (F/T) sensor at each
grasp, and may read joint torque sensors and strain gauges on a beam object;
:class:`SensorSet` says which, with one frozen specification per kind
(:class:`EncoderSpec`, :class:`ForceTorqueSpec`, :class:`JointTorqueSpec`,
:class:`StrainGaugeSpec`).  :class:`~coopctl.sim.sensors.SensorBank` simulates them.

Every channel is sampled on its own grid (multiples of ``1 / rate`` from t = 0),
read ``delay`` later, and gives ``bias`` + white Gaussian noise (standard deviation
``noise``) on the true value, rounded to a multiple of ``resolution``.

The defaults are those of real parts:

* Encoders: a 20-bit single-turn absolute encoder on every joint, 2 pi / 2^20 rad =
  5.99e-6 rad per count (Yaskawa Sigma-7 SERVOPACK SGD7S manual, "Encoder Resolution
  in the Servomotor Model Number" (Fig. 128): the SGMCS direct-drive servomotors,
  whose encoder turns with the joint, have a "20-bit single-turn absolute encoder,
  1,048,576" pulses per revolution).  A digital absolute encoder outputs a count, so
  its error is its quantisation: no white noise and no bias by default (its
  accuracy, a repeatable error that depends on the position, is not modelled).
* Wrist F/T: an ATI Delta with the SI-330-30 calibration (ranges Fx, Fy +-330 N,
  Fz +-990 N, Tx, Ty, Tz +-30 N m).  Resolution 1/16 N in Fx, Fy and 0.00375 N m in
  the torques (ATI F/T transducer manual 9620-05-Transducer Section, section 5.14, as
  quoted for an SI-330-30 unit with its figures measured on the Net F/T);
  this model uses 1/16 N in Fz too, where ATI gives 1/8 N.  Force noise 0.044 N
  (standard deviation measured on that unit's Fz, unfiltered, at the Net F/T's
  internal 7 kHz; the Net F/T decimates without filtering, so it is the same at any
  output rate).  Sample rate 1 kHz, one of the Net F/T's output rates (the integer
  fractions of its internal 7000 Hz).  The range covers the paper's cell (grasp
  forces of tens to a few hundred N); the SI-660-60 calibration doubles it.
* Joint torque sensors: none by default (a cell of the paper's arms has none).
* Strain gauges: none by default; each a foil gauge (gauge factor about 2, e.g. HBK
  LY series or Micro-Measurements CEA, 350 ohm) in a quarter bridge on a 24-bit input.

Figures not confirmed from a data sheet (typical of their class, chosen here): the
F/T torque noise, 0.00264 N m, the force noise scaled by the torque-to-force
resolution ratio (0.00375 / 0.0625); the 1 ms delay and the 1 kHz encoder rate,
typical of a fieldbus servo loop; the joint torque sensor's figures (typical of a
strain-gauge joint torque sensor: 0.05 N m noise, 0.01 N m resolution); the strain
gauges' resolution, 6e-9 (24 bits over +-25 mV/V, read in a quarter bridge of gauge
factor 2 as 4 / 2 times that in strain) and noise, 1 microstrain: no amplifier data
sheet figure was found to cite; the floor, the 350 ohm bridge's Johnson noise
(2.4 nV/sqrt(Hz)) over the 500 Hz band of a 1 kHz rate at 5 V excitation (2.5 uV a
microstrain), is 0.02 microstrain, and 1 microstrain leaves fifty times that for
the amplifier and the leads' pick-up on a moving part.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import TYPE_CHECKING, Literal

from coopctl.errors import ConfigError
from coopctl.sim.signals import Sensing

if TYPE_CHECKING:
    from coopctl.model.system import CooperativeSystem

#: Counts per revolution of the default encoder (20 bits).
ENCODER_COUNTS = 2**20
#: The default encoder's resolution [rad per count]: 2 pi / 2^20.
ENCODER_RESOLUTION = 2.0 * math.pi / ENCODER_COUNTS
#: The default wrist F/T's force resolution [N] (ATI Delta SI-330-30, Fx and Fy).
FT_FORCE_RESOLUTION = 1.0 / 16.0
#: The default wrist F/T's torque resolution [N m] (ATI Delta SI-330-30).
FT_TORQUE_RESOLUTION = 0.00375
#: The default wrist F/T's force noise, standard deviation [N] (measured, Fz, 7 kHz).
FT_FORCE_NOISE = 0.044
#: The default wrist F/T's torque noise [N m]: the force noise scaled by the
#: resolution ratio, 0.044 N * 0.00375 / 0.0625 (unconfirmed).
FT_TORQUE_NOISE = 0.00264
#: Every default channel's delay [s] and sample rate [Hz].
DEFAULT_DELAY = 1e-3
DEFAULT_RATE = 1e3
#: The default strain gauges' noise and resolution [m/m], (4 / 2) 50e-3 / 2^24 (chosen).
STRAIN_NOISE = 1e-6
STRAIN_RESOLUTION = 2.0 * 50e-3 / 2**24

Kind = Literal["cell", "oracle"]


def _check_channel(spec: object, section: str) -> None:
    """Raise a ConfigError naming ``plant.sensors.<section>.<field>`` for a bad figure.

    Noise, resolution and delay must be finite and >= 0 (resolution 0: no
    quantisation), the rate > 0 (infinite: every plant step), a bias finite.
    """
    for f in fields(spec):  # type: ignore[arg-type]
        value = getattr(spec, f.name)
        name = f"plant.sensors.{section}.{f.name}"
        if f.name == "nodes":   # not a figure: StrainGaugeSpec checks its nodes
            continue
        if f.name == "bias":
            values = value if isinstance(value, tuple) else (value,)
            if not all(isinstance(v, int | float) and math.isfinite(v) for v in values):
                raise ConfigError(name, f"must be finite numbers [sensor units], got {value!r}")
        elif f.name == "rate":
            if not (isinstance(value, int | float) and value > 0):
                raise ConfigError(name, f"the sample rate must be > 0 Hz, got {value!r}")
        elif not (isinstance(value, int | float) and math.isfinite(value) and value >= 0):
            raise ConfigError(name, f"must be finite and >= 0, got {value!r}")


@dataclass(frozen=True)
class EncoderSpec:
    """The arms' joint encoders (one spec for all of them).

    Attributes
    ----------
    resolution
        One count [rad, m for a prismatic joint]; 0: no quantisation.  Default
        2 pi / 2^20 (a 20-bit absolute encoder, module docstring).
    noise
        Standard deviation of the white noise on each reading [rad or m].
    bias
        Offset added to every reading [rad or m].
    delay
        Time from a sample to its reading [s].
    rate
        Sample rate [Hz]; ``math.inf``: every plant step.
    """

    resolution: float = ENCODER_RESOLUTION
    noise: float = 0.0
    bias: float = 0.0
    delay: float = DEFAULT_DELAY
    rate: float = DEFAULT_RATE

    def __post_init__(self) -> None:
        """Check every figure (ConfigError naming ``plant.sensors.encoders.<field>``)."""
        _check_channel(self, "encoders")


@dataclass(frozen=True)
class ForceTorqueSpec:
    """The wrist six-axis force/torque sensors (one spec for all of them).

    Attributes
    ----------
    force_noise, torque_noise
        Standard deviations of the white noise on each force [N] and torque [N m]
        component.
    force_resolution, torque_resolution
        One count of a force [N] and of a torque [N m] component; 0: none.
    bias
        Offset added to the reading in the sensor's frame: one number for every
        component, or one per component, planar (fx, fy, mz) or spatial
        (fx, fy, fz, mx, my, mz) [N, N m].
    delay
        Time from a sample to its reading [s].
    rate
        Sample rate [Hz]; ``math.inf``: every plant step.
    """

    force_noise: float = FT_FORCE_NOISE
    torque_noise: float = FT_TORQUE_NOISE
    force_resolution: float = FT_FORCE_RESOLUTION
    torque_resolution: float = FT_TORQUE_RESOLUTION
    bias: float | tuple[float, ...] = 0.0
    delay: float = DEFAULT_DELAY
    rate: float = DEFAULT_RATE

    def __post_init__(self) -> None:
        """Check every figure (ConfigError naming ``plant.sensors.force_torque.<field>``)."""
        _check_channel(self, "force_torque")
        if isinstance(self.bias, tuple) and len(self.bias) not in (3, 6):
            raise ConfigError("plant.sensors.force_torque.bias",
                              f"give one number, or 3 (planar: fx, fy, mz) or 6 (spatial) "
                              f"[N, N m], got {len(self.bias)}")

    def per_axis(self, dim: int) -> tuple[tuple[float, ...], tuple[float, ...],
                                          tuple[float, ...]]:
        """Return the bias, noise and resolution of each of the ``dim`` components.

        Parameters
        ----------
        dim
            3 (planar: fx, fy, mz) or 6 (fx, fy, fz, mx, my, mz).

        Returns
        -------
        tuple
            Bias [N, N m], noise standard deviation [N, N m] and resolution [N, N m],
            each ``dim`` values in the sensor's frame.

        Raises
        ------
        ConfigError
            (``plant.sensors.force_torque.bias``) for a per-axis bias of another size.
        """
        n_force = 2 if dim == 3 else 3
        bias = self.bias if isinstance(self.bias, tuple) else (float(self.bias),) * dim
        if len(bias) != dim:
            raise ConfigError("plant.sensors.force_torque.bias",
                              f"{len(bias)} values for a {'planar' if dim == 3 else 'spatial'}"
                              f" task: give {dim} (or one number)")
        noise = (self.force_noise,) * n_force + (self.torque_noise,) * (dim - n_force)
        res = (self.force_resolution,) * n_force + (self.torque_resolution,) * (dim - n_force)
        return tuple(float(b) for b in bias), noise, res


@dataclass(frozen=True)
class JointTorqueSpec:
    """Joint torque sensors on every actuated joint (one spec for all of them).

    The defaults are typical of a strain-gauge joint torque sensor (unconfirmed:
    module docstring).

    Attributes
    ----------
    noise
        Standard deviation of the white noise on each reading [N m, N prismatic].
    resolution
        One count [N m]; 0: none.
    delay
        Time from a sample to its reading [s].
    rate
        Sample rate [Hz]; ``math.inf``: every plant step.
    """

    noise: float = 0.05
    resolution: float = 0.01
    delay: float = DEFAULT_DELAY
    rate: float = DEFAULT_RATE

    def __post_init__(self) -> None:
        """Check every figure (ConfigError naming ``plant.sensors.joint_torque.<field>``)."""
        _check_channel(self, "joint_torque")


@dataclass(frozen=True)
class StrainGaugeSpec:
    """Strain gauges on the top fibre of a beam object, at some of its FE nodes.

    Each reads the axial strain of the fibre at ``+c_y`` along R_p's y (bending about
    z plus the axial stretch, :mod:`coopctl.model.objects.strain`) [m/m]; defaults in
    the module docstring.

    Attributes
    ----------
    nodes
        The gauges' FE node indices (from 0, node 0 at the beam's -x end), distinct
        (checked against the object where it is known: ``SensorBank``).
    noise
        Standard deviation of the white noise on each reading [m/m].
    bias
        Offset added to every reading [m/m] (e.g. a zero not re-balanced).
    resolution
        One count [m/m]; 0: no quantisation.
    delay, rate
        Time from a sample to its reading [s]; sample rate [Hz] (``math.inf``: every
        plant step).
    """

    nodes: tuple[int, ...]
    noise: float = STRAIN_NOISE
    bias: float = 0.0
    resolution: float = STRAIN_RESOLUTION
    delay: float = DEFAULT_DELAY
    rate: float = DEFAULT_RATE

    def __post_init__(self) -> None:
        """Check the figures and the nodes (ConfigError naming ``plant.sensors.strain_gauges``)."""
        _check_channel(self, "strain_gauges")
        nodes = self.nodes
        if not (isinstance(nodes, tuple) and nodes and len(set(nodes)) == len(nodes) and all(
                isinstance(k, int) and not isinstance(k, bool) and k >= 0 for k in nodes)):
            raise ConfigError("plant.sensors.strain_gauges.nodes", f"give one or more FE node "
                              f"indices (integers >= 0, none listed twice), got {nodes!r}")


@dataclass(frozen=True)
class SensorSet:
    """Which sensors a cell has and what they are.

    Attributes
    ----------
    kind
        ``cell``: what a real cell reads (the channels below, no plant state);
        ``oracle``: the plant's own state too, delayed and noisy as ``oracle`` says
        (for comparison studies).
    encoders
        The joint encoders' spec.
    encoder_mask
        Per arm, one flag per joint (passive joints included): whether its encoder
        is read; None: every joint's.
    force_torque
        The wrist F/T sensors' spec; None: no F/T sensors.
    ft_grasps
        Per grasp, whether it has a wrist F/T sensor; None: every grasp.
    joint_torque
        The joint torque sensors' spec; None: none.
    strain_gauges
        The strain gauges on a beam object; None (default): none.
    oracle
        Delay and noise of the plant state the ``oracle`` set gives
        (``plant.sensing``); must be the default (none) for a ``cell``.
    """

    kind: Kind = "cell"
    encoders: EncoderSpec = field(default_factory=EncoderSpec)
    encoder_mask: tuple[tuple[bool, ...], ...] | None = None
    force_torque: ForceTorqueSpec | None = field(default_factory=ForceTorqueSpec)
    ft_grasps: tuple[bool, ...] | None = None
    joint_torque: JointTorqueSpec | None = None
    oracle: Sensing = field(default_factory=Sensing)
    strain_gauges: StrainGaugeSpec | None = None

    def __post_init__(self) -> None:
        """Check the kind, the masks' types; a cell has no oracle sensing, an oracle no gauges."""
        if self.kind not in ("cell", "oracle"):
            raise ConfigError("plant.sensors.set", f"'cell' or 'oracle', got {self.kind!r}")
        if self.kind == "cell" and self.oracle != Sensing():
            raise ConfigError("plant.sensing", "a cell's sensors give no plant state, so "
                              "plant.sensing (the oracle's delay and noise) must stay at its "
                              "defaults; set plant.sensors.set: oracle to use it, or give the "
                              "delay and noise of plant.sensors' channels")
        if self.kind == "oracle" and self.strain_gauges is not None:
            raise ConfigError("plant.sensors.strain_gauges", "the oracle set reads the plant's "
                              "state, not a cell's channels: remove the gauges, or set "
                              "plant.sensors.set: cell")
        mask = self.encoder_mask
        if mask is not None and not all(isinstance(m, tuple) and all(
                isinstance(b, bool) for b in m) for m in mask):
            raise ConfigError("plant.sensors.encoders.off",
                              "the encoder mask holds one tuple of bools per arm")
        grasps = self.ft_grasps
        if grasps is not None and not all(isinstance(b, bool) for b in grasps):
            raise ConfigError("plant.sensors.force_torque.grasps",
                              "the F/T mask holds one bool per grasp")

    def encoders_on(self, system: CooperativeSystem) -> tuple[tuple[bool, ...], ...]:
        """Return per arm, per joint, whether its encoder is read, checked against ``system``.

        Raises
        ------
        ConfigError
            (``plant.sensors.encoders.off``) for a mask of other sizes.
        """
        if self.encoder_mask is None:
            return tuple((True,) * arm.n_joints for arm in system.arms)
        sizes = [len(m) for m in self.encoder_mask]
        want = [arm.n_joints for arm in system.arms]
        if sizes != want:
            raise ConfigError("plant.sensors.encoders.off",
                              f"the encoder mask has {sizes} joints per arm, the system {want}")
        return self.encoder_mask

    def ft_on(self, system: CooperativeSystem) -> tuple[bool, ...]:
        """Return per grasp whether it has a wrist F/T sensor, checked against ``system``.

        Raises
        ------
        ConfigError
            (``plant.sensors.force_torque.grasps``) for a mask of another size.
        """
        n = len(system.grasps)
        if self.force_torque is None:
            return (False,) * n
        if self.ft_grasps is None:
            return (True,) * n
        if len(self.ft_grasps) != n:
            raise ConfigError("plant.sensors.force_torque.grasps",
                              f"{len(self.ft_grasps)} flags for {n} grasps")
        return self.ft_grasps


def cell_sensors(system: CooperativeSystem) -> SensorSet:
    """Return the default sensors of a cell of ``system`` (module docstring).

    An encoder on every joint (passive ones included), a wrist F/T sensor at every
    grasp, no joint torque sensors; each channel 1 ms late, sampled at 1 kHz.
    """
    return SensorSet(
        kind="cell", encoders=EncoderSpec(),
        encoder_mask=tuple((True,) * arm.n_joints for arm in system.arms),
        force_torque=ForceTorqueSpec(), ft_grasps=(True,) * len(system.grasps),
        joint_torque=None)


def oracle_sensors(sensing: Sensing | None = None) -> SensorSet:
    """Return the oracle set: the plant's own state, with ``sensing``'s delay and noise.

    Its encoders and wrist F/T sensors (every joint, every grasp) are perfect (no
    noise, bias or quantisation) and read every plant step, as late as the state
    (``sensing.delay``), so that a controller written for a cell runs on it too.
    """
    sn = Sensing() if sensing is None else sensing
    return SensorSet(
        kind="oracle",
        encoders=EncoderSpec(resolution=0.0, delay=sn.delay, rate=math.inf),
        force_torque=ForceTorqueSpec(force_noise=0.0, torque_noise=0.0, force_resolution=0.0,
                                     torque_resolution=0.0, delay=sn.delay, rate=math.inf),
        joint_torque=None, oracle=sn)


#: The oracle set with the default sensing: the plant's own state, no delay, no noise.
ORACLE = oracle_sensors()
