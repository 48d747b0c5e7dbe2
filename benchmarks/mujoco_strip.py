"""MuJoCo model of paper_flexible: two planar 3R arms holding a lumped steel strip.

Benchmark-only peer of coopctl's plant (issue 4); needs the optional extra
``bench`` (``pip install mujoco``).  The MJCF is generated as a string from the
raw YAML mapping of a planar config (arm MDH tables, bases, strip geometry and
material, grasps, nominal pose), sharing no code with coopctl.

Model
-----
* Motion in the x-y plane, every joint a hinge about +z, gravity from the config
  (``0 -9.81 0``).  Each arm is a chain of bodies at the MDH frames
  (``Trans_x(d_j) Rot_z(q_j)``; only alpha = 0, b = r = gamma = 0 rows, i.e.
  planar tables), mass ``M_j`` and inertia ``ZZ_j`` at the frame origin (the
  centre of mass, MX = MY = 0); ``XX = YY = ZZ`` keeps the tensor physical.
  The nominal joint angles (closed-form planar IK of the nominal pose, elbows
  from the config) are baked into the body frames and given as the joints'
  ``ref``, so ``qpos`` holds the MDH joint angles and ``qpos0`` is the nominal
  configuration with the strip straight.
* The strip is K rigid segments of length l = L/K (mass rho A l, I_zz = m l^2/12
  about each centre), a chain hanging from arm 1's grasp frame (grasp 1 at the
  strip's -x end).  Bending is lumped into rotational springs: the K - 1 joints
  between segments have k = E I / l (the standard lumped spring: one segment's
  bending compliance), and the two grasp points carry a half-cell spring
  k = 2 E I / l, because the first and last segment's angle is the strip's
  slope at l/2 from the grasp, not at the grasp.  These end springs make the
  lumped chain converge as 1/K^2; welding the end segments rigidly to the arms
  (as tests/reference/deformable.py does) gives only 1/K, since the rigid end
  segments then take the grasp moments.  At grasp 1 the spring is the hinge
  between arm 1's last link and segment 0; at grasp 2 the chain is closed by a
  ``connect`` equality (the strip's end point on arm 2's grasp point, in-plane
  position) and the rotational end spring is a fixed tendon: the relative angle
  of the last segment and arm 2's grasp frame is a linear combination of the
  hinge angles in a planar chain, ``sum(q_arm1) + sum(q_strip) - sum(q_arm2)``.
* The strip is axially rigid.  Acceptable here: its first axial mode is near
  c / 2L = 4.3 kHz (c = sqrt(E / rho)), and the closed-chain frequencies
  compared (0.70, 2.66, 44.7 Hz) are bending modes with the arms; coopctl's FE
  beam has the axial stretch, and the chain converges onto its frequencies
  (0.05 % at K = 80).
* Damping: stiffness-proportional (Rayleigh beta) on every spring, beta =
  2 zeta / omega_1 with the config's modal ratio zeta and omega_1 the strip's
  first free-free bending frequency (44.3 Hz), so zeta = 0.002 there and grows
  in proportion to the frequency above.  The arm joints have no damping.
* Arm 1's three joints carry motors (``ctrl`` = joint torque, unlimited); arm
  2's joints are passive, as in case 2.
* The closure is a soft constraint in MuJoCo; its ``solref`` time constant is a
  parameter (default 2 timesteps, MuJoCo's own floor) and ``solimp`` is close
  to 1, so the closure's own dynamics sit far above the strip's modes.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

try:
    import mujoco
except ImportError:  # the benchmark skips; the builder (string) still works
    mujoco = None


def _rotz_quat(angle: float) -> str:
    return f"{np.cos(angle / 2):.17g} 0 0 {np.sin(angle / 2):.17g}"


def _planar_table(mdh: list[dict[str, Any]]) -> tuple[list[float], list[tuple[float, float]],
                                                      float]:
    """Link offsets d_j (revolute rows), (mass, ZZ) per link, and the grasp offset."""
    d, inertia, tool = [], [], 0.0
    for row in mdh:
        for key in ("alpha", "b", "r", "gamma", "MX", "MY", "MZ"):
            if abs(float(row.get(key, 0.0))) > 0.0:
                raise ValueError(f"only planar MDH tables (nonzero {key})")
        if row["sigma"] == 0:
            d.append(float(row.get("d", 0.0)))
            inertia.append((float(row["M"]), float(row["ZZ"])))
        elif row["sigma"] == 2:
            tool = float(row.get("d", 0.0))
        else:
            raise ValueError("only revolute joints")
    return d, inertia, tool


def planar_ik(d: list[float], tool: float, base: np.ndarray, grasp: np.ndarray,
              phi: float, elbow: str) -> np.ndarray:
    """Closed-form IK of a planar 3R arm (d1 = 0): grasp point and frame-4 angle phi."""
    if len(d) != 3 or d[0] != 0.0:
        raise ValueError("planar 3R arms with d1 = 0 only")
    a2, a3 = d[1], d[2]
    w = grasp - tool * np.array([np.cos(phi), np.sin(phi)]) - base
    c2 = (w @ w - a2**2 - a3**2) / (2 * a2 * a3)
    if abs(c2) > 1:
        raise ValueError("grasp out of reach")
    q2 = np.arccos(c2) * (1.0 if elbow == "positive" else -1.0)
    q1 = np.arctan2(w[1], w[0]) - np.arctan2(a3 * np.sin(q2), a2 + a3 * np.cos(q2))
    return np.array([q1, q2, phi - q1 - q2])


@dataclass(frozen=True)
class StripParams:
    """Lumped strip values."""

    length: float
    segments: int
    seg_length: float
    seg_mass: float
    seg_izz: float
    ei: float
    k_inner: float
    k_end: float
    beta: float


def strip_params(obj: dict[str, Any], segments: int) -> StripParams:
    """Segment mass and inertia, spring stiffnesses and the damping coefficient."""
    sec, mat = obj["section"], obj["material"]
    if obj["type"] != "beam" or sec["type"] != "rectangle":
        raise ValueError("a beam with a rectangular section")
    length, h, w = float(obj["length"]), float(sec["height"]), float(sec["width"])
    rho, e = float(mat["density"]), float(mat["E"])
    area, ei = h * w, e * w * h**3 / 12.0  # bending in the plane: the height is in-plane
    seg = length / segments
    m = rho * area * seg
    zeta = float(obj.get("damping", {}).get("ratio", 0.0))
    omega1 = 4.730040745**2 / length**2 * np.sqrt(ei / (rho * area))  # first free-free mode
    return StripParams(length, segments, seg, m, m * seg**2 / 12.0, ei, ei / seg,
                       2.0 * ei / seg, 2.0 * zeta / omega1)


def nominal_joints(cfg: dict[str, Any]) -> list[np.ndarray]:
    """Joint angles of each arm at the nominal pose (undeformed strip)."""
    pose = np.asarray(cfg["nominal"]["pose"], float)
    c, s = np.cos(pose[2]), np.sin(pose[2])
    rot = np.array([[c, -s], [s, c]])
    by_arm = {g["arm"]: g for g in cfg["grasps"]}
    out = []
    for arm in cfg["arms"]:
        d, _, tool = _planar_table(arm["mdh"])
        g = by_arm[arm["name"]]
        gp = pose[:2] + rot @ np.asarray(g["position"], float)[:2]
        phi = pose[2] + float(g.get("rpy", [0, 0, 0])[2])
        base = np.asarray(arm.get("base", {}).get("position", [0, 0, 0]), float)[:2]
        out.append(planar_ik(d, tool, base, gp, phi, arm.get("ik", {}).get("elbow",
                                                                            "positive")))
    return out


def build_mjcf(cfg: dict[str, Any], segments: int, timestep: float,
               integrator: str = "Euler", gravity: bool = True,
               constraint_timeconst: float | None = None,
               solimp: tuple[float, float, float] = (0.9999, 0.9999, 0.001),
               damping: bool = True) -> str:
    """The MJCF of the cell as a string (see the module docstring)."""
    if cfg["task"] != "planar" or len(cfg["arms"]) != 2:
        raise ValueError("two planar arms")
    sp = strip_params(cfg["object"], segments)
    half = 0.5 * sp.length
    arm1, arm2 = cfg["arms"]
    g1, g2 = ({g["arm"]: g for g in cfg["grasps"]}[a["name"]] for a in (arm1, arm2))
    for g, x in ((g1, -half), (g2, half)):
        if g["type"] != "planar" or not np.allclose(g["position"], [x, 0.0, 0.0]):
            raise ValueError("planar grasps at the strip's ends (arm 1 at -L/2, arm 2 at +L/2)")
    qn = nominal_joints(cfg)
    beta = sp.beta if damping else 0.0
    tc = 2.0 * timestep if constraint_timeconst is None else constraint_timeconst
    grav = cfg.get("gravity", [0, 0, -9.81]) if gravity else [0.0, 0.0, 0.0]

    def arm_bodies(k: int, arm: dict[str, Any], inner: str) -> str:
        d, inertia, tool = _planar_table(arm["mdh"])
        base = arm.get("base", {}).get("position", [0, 0, 0])
        xml, close = "", ""
        for j, (dj, (mass, izz)) in enumerate(zip(d, inertia, strict=True)):
            pos = " ".join(f"{v:.17g}" for v in base) if j == 0 else f"{dj:.17g} 0 0"
            xml += (f'<body name="a{k}_l{j + 1}" pos="{pos}" quat="{_rotz_quat(qn[k][j])}">'
                    f'<joint name="a{k}_j{j + 1}" type="hinge" axis="0 0 1" '
                    f'ref="{qn[k][j]:.17g}"/>'
                    f'<inertial pos="0 0 0" mass="{mass:.17g}" '
                    f'diaginertia="{izz:.17g} {izz:.17g} {izz:.17g}"/>\n')
            close += "</body>"
        xml += f'<site name="a{k}_grasp" pos="{tool:.17g} 0 0"/>\n'
        # grasp 1's frame coincides with the object's axes (rpy 0 checked below)
        return xml + inner.replace("@TOOL@", f"{tool:.17g}") + close + "\n"

    if abs(float(g1.get("rpy", [0, 0, 0])[2])) > 1e-12:
        raise ValueError("grasp 1's frame must be the object's axes")
    iz = f"{sp.seg_izz:.17g}"
    strip, close = "", ""
    for s in range(segments):
        pos = "@TOOL@ 0 0" if s == 0 else f"{sp.seg_length:.17g} 0 0"
        k_s = sp.k_end if s == 0 else sp.k_inner
        strip += (f'<body name="seg{s}" pos="{pos}">'
                  f'<joint name="s{s}" type="hinge" axis="0 0 1" stiffness="{k_s:.17g}" '
                  f'damping="{beta * k_s:.17g}"/>'
                  f'<inertial pos="{0.5 * sp.seg_length:.17g} 0 0" mass="{sp.seg_mass:.17g}" '
                  f'diaginertia="{iz} {iz} {iz}"/>\n')
        close += "</body>"
    strip += close
    tendon = "".join(f'<joint joint="a0_j{j}" coef="1"/>' for j in (1, 2, 3))
    tendon += "".join(f'<joint joint="s{s}" coef="1"/>' for s in range(segments))
    tendon += "".join(f'<joint joint="a1_j{j}" coef="-1"/>' for j in (1, 2, 3))
    # rest length of the grasp-2 spring: the relative angle at the nominal configuration
    rest = float(np.sum(qn[0]) - np.sum(qn[1]))
    si = " ".join(f"{v:.17g}" for v in solimp)
    motors = "".join(f'<motor name="m{j}" joint="a0_j{j}" gear="1"/>' for j in (1, 2, 3))
    return f"""<mujoco model="{cfg.get('name', 'cell')}_lumped_K{segments}">
<compiler angle="radian"/>
<option timestep="{timestep:.17g}" integrator="{integrator}"
        gravity="{grav[0]:.17g} {grav[1]:.17g} {grav[2]:.17g}"/>
<worldbody>
{arm_bodies(0, arm1, strip)}{arm_bodies(1, arm2, "")}</worldbody>
<equality>
<connect name="grasp2" body1="seg{segments - 1}" body2="a1_l3"
         anchor="{sp.seg_length:.17g} 0 0" solref="{tc:.17g} 1" solimp="{si}"/>
</equality>
<tendon>
<fixed name="grasp2_spring" stiffness="{sp.k_end:.17g}" damping="{beta * sp.k_end:.17g}"
       springlength="{rest:.17g}">
{tendon}
</fixed>
</tendon>
<actuator>{motors}</actuator>
</mujoco>
"""


def load(cfg: dict[str, Any], segments: int, timestep: float, **kw: Any) -> Any:
    """Compile the MJCF (``mujoco.MjModel``)."""
    if mujoco is None:
        raise ImportError("mujoco is not installed (pip install mujoco)")
    return mujoco.MjModel.from_xml_string(build_mjcf(cfg, segments, timestep, **kw))


# ------------------------------------------------------------- linearisation
def _gravity_off(model: Any) -> Any:
    model.opt.gravity[:] = 0.0
    return model


def frequencies_transition(model: Any, eps: float = 1e-7) -> np.ndarray:
    """Closed-chain frequencies [Hz] from ``mjd_transitionFD`` at the model's own step.

    Gravity off, at rest at qpos0 (the nominal, undeformed configuration).  The
    discrete map A_d is turned into continuous eigenvalues lambda = log(mu)/h; the
    natural frequencies are |lambda| / 2 pi of the lightly damped oscillatory
    pairs (damping ratio below 0.3: this leaves out the closure's own, critically
    damped soft-constraint dynamics), ascending, zero mechanism modes left out.
    """
    _gravity_off(model)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    n = 2 * model.nv + model.na
    a = np.zeros((n, n))
    mujoco.mjd_transitionFD(model, data, eps, True, a, None, None, None)
    mu = np.linalg.eigvals(a).astype(complex)
    lam = np.log(mu) / model.opt.timestep
    lam = lam[(lam.imag > 0) & (np.abs(lam) > 1e-2)]
    zeta = -lam.real / np.abs(lam)
    return np.sort(np.abs(lam[zeta < 0.3])) / (2 * np.pi)


def frequencies_projected(model: Any, eps: float = 1e-6) -> np.ndarray:
    """Frequencies [Hz] with the closure hard: eigenproblem on null(J_c).

    M from ``mj_fullM``, K by central differences of ``qfrc_passive`` (springs and
    tendon; gravity off, no preload at qpos0 so no geometric stiffness), J_c the
    in-plane rows of the connect constraint from ``mj_jac`` at its two anchor points.
    """
    _gravity_off(model)
    data = mujoco.MjData(model)
    nv = model.nv
    mujoco.mj_forward(model, data)
    mass = np.zeros((nv, nv))
    mujoco.mj_fullM(model, data, mass)
    stiff = np.zeros((nv, nv))
    q0 = data.qpos.copy()
    for i in range(nv):
        col = []
        for sgn in (1, -1):
            data.qpos[:] = q0
            data.qpos[i] += sgn * eps
            mujoco.mj_forward(model, data)
            col.append(data.qfrc_passive.copy())
        stiff[:, i] = -(col[0] - col[1]) / (2 * eps)
    data.qpos[:] = q0
    mujoco.mj_forward(model, data)
    eq = 0
    b1, b2 = model.eq_obj1id[eq], model.eq_obj2id[eq]
    jac = []
    for body, anchor in ((b1, model.eq_data[eq, 0:3]), (b2, model.eq_data[eq, 3:6])):
        point = data.xpos[body] + data.xmat[body].reshape(3, 3) @ anchor
        jp = np.zeros((3, nv))
        mujoco.mj_jac(model, data, jp, None, point, body)
        jac.append(jp)
    jc = (jac[0] - jac[1])[:2]
    u, sv, vt = np.linalg.svd(jc)
    z = vt[int(np.sum(sv > 1e-10 * sv[0])):].T
    kr, mr = z.T @ stiff @ z, z.T @ mass @ z
    lr = np.linalg.cholesky(0.5 * (mr + mr.T))
    li = np.linalg.inv(lr)
    lam = np.sort(np.linalg.eigvalsh(li @ (0.5 * (kr + kr.T)) @ li.T))
    return np.sqrt(np.clip(lam[3:], 0.0, None)) / (2 * np.pi)


# ------------------------------------------------------------------ stepping
def energy(model: Any, data: Any) -> float:
    """Kinetic plus potential (gravity, springs) energy, from MuJoCo's energy terms."""
    mujoco.mj_energyPos(model, data)
    mujoco.mj_energyVel(model, data)
    return float(data.energy[0] + data.energy[1])


def perturbed(model: Any, amplitude: float = 0.5, seed: int = 0) -> Any:
    """Data at qpos0 with a small random joint velocity [rad/s, max ``amplitude``]."""
    data = mujoco.MjData(model)
    rng = np.random.default_rng(seed)
    data.qvel[:] = amplitude * rng.uniform(-1.0, 1.0, model.nv)
    mujoco.mj_forward(model, data)
    return data


def stays_stable(model: Any, duration: float = 2.0, amplitude: float = 0.5,
                 bound: float = 2.0) -> bool:
    """Free motion (zero torque, gravity off) from a small velocity perturbation.

    Stable: no NaN or MuJoCo bad-acceleration warning (MuJoCo resets the state
    on one), and the energy stays below ``bound`` times its initial value.  The
    closure's constraint work is not in MuJoCo's energy, so the bound is loose.
    """
    _gravity_off(model)
    data = perturbed(model, amplitude)
    e0 = energy(model, data)
    steps = int(round(duration / model.opt.timestep))
    check = max(1, steps // 200)
    for i in range(steps):
        mujoco.mj_step(model, data)
        if i % check == 0 or i == steps - 1:
            if (data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number > 0
                    or not np.all(np.isfinite(data.qvel))):
                return False
            if energy(model, data) > bound * e0:
                return False
    return True


def quiet_warnings() -> None:
    """Route MuJoCo's warnings to nothing (the unstable probes of the bisection
    would otherwise print and write MUJOCO_LOG.TXT); instability is detected
    from ``data.warning`` and NaN checks instead."""
    mujoco.set_mju_user_warning(lambda msg: None)


def max_stable_step(build: Any, low: float, high: float, rel_tol: float = 0.01,
                    **stable_kw: Any) -> float:
    """Largest stable step by bisection (geometric) between a stable ``low`` and
    an unstable ``high``; ``build(dt)`` returns the model at step dt."""
    if not stays_stable(build(low), **stable_kw):
        raise RuntimeError(f"not stable at the lower bracket {low:g}")
    if stays_stable(build(high), **stable_kw):
        return high
    while high / low > 1.0 + rel_tol:
        mid = float(np.sqrt(low * high))
        if stays_stable(build(mid), **stable_kw):
            low = mid
        else:
            high = mid
    return low
