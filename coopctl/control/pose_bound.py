r"""A lower bound on how well ANY torque sequence can hold a pose (a linear program).

The cell is linearised about its static equilibrium at the hold pose
(:func:`~coopctl.model.equilibrium.static_equilibrium`,
:func:`~coopctl.control.linearization.linearize`) and sampled by zero-order hold at the
control period (:func:`~coopctl.control.linearization.zero_order_hold`):
``dx_{k+1} = A dx_k + B du_k`` with ``dx = [xi (d), q_e - q_s (N), V (d), qd_e (N)]``
(:mod:`coopctl.control.linearization` coordinates: ``xi`` the pose deviation from the
hold in world axes [m, rad], ``q_s`` the static deflection, ``V`` the twist [m/s,
rad/s]) and ``du`` the torque on top of the holding torque ``tau0`` [N m], from the
state's deviation ``dx0``.  A linear program over ``du_0 .. du_{K-1}`` (scipy's HiGHS)
then minimises the scale ``s`` with

.. math::

    |\xi_{k,i}| \le s \, b_i \quad (k = 1..K, \; i = 1..d), \qquad
    |\tau_0 + du_k| \le \ell \ \text{per joint},

``b`` the band (default 2 mm on positions, 0.01 rad on rotations), ``l`` the limit on
the TOTAL torque (holding torque included); optionally (``energy``) the vibration
energy at tick K at most 1 % of its start, imposed as a box of half-width
``sqrt(2 E_1% / (2 N))`` on each of ``omega_j (q_e - q_s)_j`` and ``qd_e,j`` (sufficient,
unit modal masses, ``omega_j^2`` the stiffness's diagonal), and optionally (``rate``)
every torque increment per tick at most ``rate`` [N m] (from the holding torque at tick
0).  ``s < 1``: the band can be held on the linear model by full-state, delay-free
control; ``s > 1``: no controller can.  The optima are bang-bang torque sequences: a
bound, not a controller to run.  The torque variables are in units of
:data:`LP_TORQUE_UNIT` and the pose rows in band units, for the LP's conditioning.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from scipy.optimize import linprog

from coopctl.control.linearization import linearize, zero_order_hold
from coopctl.control.trajectory import pose_error
from coopctl.errors import ConfigError, DimensionError
from coopctl.model.equilibrium import static_equilibrium
from coopctl.model.spatial import Array
from coopctl.model.state import SystemState
from coopctl.model.system import CooperativeSystem

#: Default band on each position coordinate [m] (issue 5: 2 mm).
POSITION_BAND = 2e-3
#: Default band on each rotation coordinate [rad] (issue 5: 0.01 rad).
ROTATION_BAND = 1e-2
#: The energy condition: the vibration energy at tick K at most this fraction of its start.
ENERGY_FRACTION = 0.01
#: The LP's torque variables are in this unit [N m] (conditioning only).
LP_TORQUE_UNIT = 100.0


@dataclass(frozen=True)
class PoseBoundModel:
    """ZOH model dx_{k+1} = A dx_k + B du_k about the static equilibrium at the hold.

    Attributes
    ----------
    A
        State transition over one period, shape (nx, nx), ``nx = 2 (d + N)``; the state
        ``[xi (d), q_e - q_s (N), V (d), qd_e (N)]``: pose deviation from the hold in
        task coordinates, world axes [m, rad], elastic deflection from the static one,
        twist of R_p [m/s, rad/s], elastic rates.
    B
        Input matrix, shape (nx, a): the torque added on top of ``tau0`` [N m], held
        over the period.
    dx0
        The initial deviation, shape (nx,), same coordinates.
    tau0
        Holding torques at the hold (a,) [N m].
    stiffness
        Modal stiffness of the elastic coordinates (N, N) (unit modal masses); (0, 0)
        for a rigid object.
    period
        Sampling period [s].
    dim, n_elastic
        d (3 planar, 6 spatial) and N.
    """

    A: Array
    B: Array
    dx0: Array
    tau0: Array
    stiffness: Array
    period: float
    dim: int
    n_elastic: int

    def __post_init__(self) -> None:
        """Convert the arrays to float and check their shapes."""
        for name in ("A", "B", "dx0", "tau0", "stiffness"):
            object.__setattr__(self, name, np.asarray(getattr(self, name), dtype=float))
        nx, n = 2 * (self.dim + self.n_elastic), self.n_elastic
        a = self.B.shape[1] if self.B.ndim == 2 else 0
        expected = {"A": (nx, nx), "B": (nx, max(a, 1)), "dx0": (nx,), "tau0": (max(a, 1),),
                    "stiffness": (n, n)}
        for name, shape in expected.items():
            if getattr(self, name).shape != shape:
                raise DimensionError(name, shape, getattr(self, name).shape)
        if not self.period > 0:
            raise ConfigError("period", f"the sampling period must be positive [s], got "
                              f"{self.period}")

    @property
    def n_actuated(self) -> int:
        """The number a of actuated joints."""
        return int(self.B.shape[1])

    def vibration_energy(self, dx: Array) -> float:
        """Vibration energy of a deviation [J].

        Parameters
        ----------
        dx
            A deviation in the model's coordinates, shape (nx,).

        Returns
        -------
        float
            ``(q_e - q_s)^T K (q_e - q_s) / 2 + qd_e^T qd_e / 2`` (unit modal masses).
        """
        d, n = self.dim, self.n_elastic
        dq, qd = dx[d:d + n], dx[2 * d + n:]
        return float(0.5 * dq @ self.stiffness @ dq + 0.5 * qd @ qd)


def pose_bound_model(system: CooperativeSystem, hold_pose: Array, state: SystemState,
                     period: float) -> PoseBoundModel:
    """Return the sampled linear model of ``system`` about its equilibrium at the hold.

    Parameters
    ----------
    system
        The cooperative system (a plant's, or a controller's own model).
    hold_pose
        The pose held: (x, y, theta) [m, rad] planar, else the 4x4 homogeneous matrix
        of R_p in the world [m].
    state
        The initial state (of ``system``): ``dx0`` is its deviation from the
        equilibrium (pose error in world axes, elastic deflection, twist, rates).
    period
        The control period [s] (zero-order hold).

    Returns
    -------
    PoseBoundModel
        ``A``, ``B``, ``dx0``, the holding torques, the modal stiffness.
    """
    hold = np.asarray(hold_pose, dtype=float)
    tau0, eq = static_equilibrium(system, hold)
    lin = linearize(system, eq, tau0)
    a_d, b_d = zero_order_hold(lin.A, lin.B, period)
    dx0 = np.concatenate([-pose_error(hold, state.pose), state.q_e - eq.q_e, state.twist,
                          state.qd_e])
    n = system.n_elastic
    stiffness = getattr(system.obj, "stiffness", None) if n else None
    k_ee = np.zeros((0, 0)) if stiffness is None else np.asarray(stiffness, dtype=float)
    return PoseBoundModel(a_d, b_d, dx0, np.asarray(tau0, dtype=float), k_ee, float(period),
                          system.dim, n)


def default_band(dim: int) -> Array:
    """Return the default band (d,): 2 mm on each position, 0.01 rad on each rotation.

    Planar (d = 3): ``[2e-3, 2e-3, 1e-2]``; spatial (d = 6): ``[2e-3]*3 + [1e-2]*3``
    [m, rad].

    Raises
    ------
    ConfigError
        (``band``) for another d: give the band.
    """
    if dim == 3:
        return np.array([POSITION_BAND, POSITION_BAND, ROTATION_BAND])
    if dim == 6:
        return np.array([POSITION_BAND] * 3 + [ROTATION_BAND] * 3)
    raise ConfigError("band", f"no default band for a pose of dimension {dim} (only 3: "
                      "planar, 6: spatial); give one value per pose coordinate")


@dataclass(frozen=True)
class PoseBound:
    """The optimum of the pose-bound LP (module docstring) on one horizon.

    Attributes
    ----------
    scale
        The LP optimum ``s``, in band units (the peak pose deviation over ticks 1..K
        divided by the band, worst coordinate); None if the LP is infeasible or not
        solved (``status`` says why).
    horizon
        K, the number of ticks.
    limit
        Box on the total torque of each actuated joint (a,) [N m].
    energy_condition
        Whether the energy condition was imposed.
    rate
        Bound on each torque increment per tick [N m], or None.
    band
        The band (d,) [m, rad].
    status
        HiGHS' message.
    solve_time
        Wall time of the LP solve alone [s] (the construction is not counted).
    pose
        The optimal pose deviation at ticks 1..K (K, d) [m, rad, world axes],
        re-simulated step by step on ``A``, ``B``; None unless solved.
    tau
        The optimal total torques at ticks 0..K-1 (K, a) [N m]; None unless solved.
    peak
        ``max_k |pose_k|`` per coordinate (d,) [m, rad]; None unless solved.
    free_peak
        The same under the holding torque alone (d,) [m, rad] (always set).
    energy_final_ratio
        Vibration energy at tick K over that at the start; None unless solved or if
        the start has no vibration energy.
    """

    scale: float | None
    horizon: int
    limit: Array
    energy_condition: bool
    rate: float | None
    band: Array
    status: str
    solve_time: float
    pose: Array | None = None
    tau: Array | None = None
    peak: Array | None = None
    free_peak: Array | None = None
    energy_final_ratio: float | None = None


def _positive_vector(value: ArrayLike, size: int, name: str, what: str) -> Array:
    """``value`` as a positive finite vector (size,): a scalar is broadcast."""
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        arr = np.full(size, float(arr))
    if arr.shape != (size,):
        raise ConfigError(name, f"give one value or {size} ({what}), got shape {arr.shape}")
    if not np.all(np.isfinite(arr) & (arr > 0)):
        raise ConfigError(name, f"every value must be positive and finite, got {arr}")
    return arr


def _check_scalars(horizon: int, rate: float | None) -> None:
    """Refuse a horizon below 1 tick or a non-positive rate bound."""
    if isinstance(horizon, bool) or not isinstance(horizon, int | np.integer) or horizon < 1:
        raise ConfigError("horizon", f"the horizon is a number of ticks >= 1, got {horizon!r}")
    if rate is not None and not (np.isfinite(rate) and rate > 0):
        raise ConfigError("rate", f"the torque-rate bound must be positive [N m per tick] "
                          f"or None, got {rate}")


def _free_pose(model: PoseBoundModel, horizon: int) -> Array:
    """Return the pose deviation at ticks 0..K (K+1, d) [m, rad] under tau0 alone."""
    free = np.zeros((horizon + 1, model.dim))
    x = model.dx0.copy()
    for k in range(horizon + 1):
        free[k] = x[:model.dim]
        x = model.A @ x
    return free


def _responses(model: PoseBoundModel, horizon: int) -> tuple[Array, Array]:
    """Return the condensed maps of the inputs ``du_0..du_{K-1}`` (a K,).

    Returns the pose at ticks 1..K (d K, a K), block (k-1, j) = ``(A^{k-1-j} B)[:d]``
    (block lower triangular Toeplitz), and the state at tick K (nx, a K).
    """
    d, (nx, nu) = model.dim, model.B.shape
    markov = np.zeros((horizon, nx, nu))
    p = model.B.copy()
    for i in range(horizon):
        markov[i] = p
        p = model.A @ p
    resp = np.zeros((horizon, d, horizon, nu))
    for lag in range(horizon):
        rows = np.arange(lag, horizon)
        resp[rows, :, rows - lag, :] = markov[lag, :d]
    final = markov[::-1].transpose(1, 0, 2).reshape(nx, horizon * nu)
    return resp.reshape(d * horizon, nu * horizon), final


def _energy_rows(model: PoseBoundModel, final: Array, horizon: int) -> tuple[Array, Array]:
    """Return the energy condition's rows ``M u <= b`` (4 N, a K + 1), scaled inputs."""
    d, n = model.dim, model.n_elastic
    # [omega (q_e - q_s), qd_e] at tick K, each within sqrt(2 E_1% / (2 N)).
    omega = np.sqrt(np.maximum(np.diag(model.stiffness), 0.0))
    sel = np.zeros((2 * n, final.shape[0]))
    sel[:n, d:d + n] = np.diag(omega)
    sel[n:, 2 * d + n:] = np.eye(n)
    x_free = np.linalg.matrix_power(model.A, horizon) @ model.dx0
    box = np.sqrt(2 * ENERGY_FRACTION * model.vibration_energy(model.dx0) / (2 * n))
    m_e = sel @ final * LP_TORQUE_UNIT
    z0 = sel @ x_free
    zeros = np.zeros((2 * n, 1))
    return (np.vstack([np.hstack([m_e, zeros]), np.hstack([-m_e, zeros])]),
            np.concatenate([box - z0, box + z0]))


def _rate_rows(nu: int, horizon: int, rate: float) -> tuple[Array, Array]:
    """Return the rate rows (2 a K, a K + 1): ``|u_k - u_{k-1}| <= rate``, u_{-1} = 0."""
    diff = np.eye(nu * horizon) - np.eye(nu * horizon, k=-nu)
    diff = np.hstack([diff, np.zeros((nu * horizon, 1))])
    return np.vstack([diff, -diff]), np.full(2 * nu * horizon, rate / LP_TORQUE_UNIT)


def _solution(model: PoseBoundModel, u: Array) -> dict[str, Any]:
    """Re-simulate the inputs (K, a) [N m] on the model: pose, torques, energy ratio."""
    x = model.dx0.copy()
    pose = np.zeros((u.shape[0], model.dim))
    for k in range(u.shape[0]):
        x = model.A @ x + model.B @ u[k]
        pose[k] = x[:model.dim]
    e0 = model.vibration_energy(model.dx0)
    return {"pose": pose, "tau": model.tau0 + u, "peak": np.abs(pose).max(axis=0),
            "energy_final_ratio": model.vibration_energy(x) / e0 if e0 > 0 else None}


def pose_lower_bound(model: PoseBoundModel, horizon: int, limit: float | ArrayLike,
                     energy: bool, rate: float | None = None,
                     band: ArrayLike | None = None) -> PoseBound:
    """Solve the pose-bound LP (module docstring) over ``horizon`` ticks.

    Parameters
    ----------
    model
        The sampled linear model (:func:`pose_bound_model`).
    horizon
        K, the number of ticks (>= 1): the pose is bounded at ticks 1..K.
    limit
        Box on the total torque [N m]: one value for every joint or one per actuated
        joint (a,) (as ``controller.distribution.tau_limit``).
    energy
        Impose the vibration energy at tick K at most 1 % of its start (ignored for a
        model without elastic coordinates).
    rate
        Bound on each torque increment per tick [N m] (None: none).
    band
        The band (d,) [m, rad]; default :func:`default_band`.

    Returns
    -------
    PoseBound
        The scale ``s`` and the optimal sequence, re-simulated on the model.

    Raises
    ------
    ConfigError
        (``horizon``, ``limit``, ``rate``, ``band``) for a horizon below 1, a
        non-positive limit, rate or band, or a limit or band of the wrong size.
    """
    _check_scalars(horizon, rate)
    d, n, nu = model.dim, model.n_elastic, model.n_actuated
    lim = _positive_vector(limit, nu, "limit", "one per actuated joint [N m]")
    bnd = _positive_vector(default_band(d) if band is None else band, d, "band",
                           "one per pose coordinate [m, rad]")
    free = _free_pose(model, horizon)
    resp, final = _responses(model, horizon)
    rows = np.tile(bnd, horizon)
    h_s = resp * LP_TORQUE_UNIT / rows[:, None]
    f_s = free[1:].ravel() / rows
    col = -np.ones((d * horizon, 1))
    a_ub = [np.hstack([h_s, col]), np.hstack([-h_s, col])]
    b_ub = [-f_s, f_s]
    if energy and n:
        m_e, b_e = _energy_rows(model, final, horizon)
        a_ub.append(m_e)
        b_ub.append(b_e)
    if rate is not None:
        m_r, b_r = _rate_rows(nu, horizon, rate)
        a_ub.append(m_r)
        b_ub.append(b_r)
    lo, hi = (-lim - model.tau0) / LP_TORQUE_UNIT, (lim - model.tau0) / LP_TORQUE_UNIT
    bounds = [(float(lo[i % nu]), float(hi[i % nu])) for i in range(nu * horizon)] + \
        [(0.0, None)]
    cost = np.zeros(nu * horizon + 1)
    cost[-1] = 1.0
    start = time.perf_counter()
    res = linprog(cost, A_ub=np.vstack(a_ub), b_ub=np.concatenate(b_ub), bounds=bounds,
                  method="highs")
    head: dict[str, Any] = {"horizon": int(horizon), "limit": lim, "energy_condition": bool(energy),
            "rate": None if rate is None else float(rate), "band": bnd,
            "status": str(res.message), "solve_time": time.perf_counter() - start,
            "free_peak": np.abs(free[1:]).max(axis=0)}
    if res.status != 0:
        return PoseBound(scale=None, **head)
    u = res.x[:-1].reshape(horizon, nu) * LP_TORQUE_UNIT
    return PoseBound(scale=float(res.x[-1]), **head, **_solution(model, u))
