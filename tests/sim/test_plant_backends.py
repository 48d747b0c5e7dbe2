"""The plant on the compiled core against the plant on the Python backend: 1 s each.

On the compiled backend the plant's step is the core's (``system.compiled_step``: the
closure, the terms, the Newton iterations and the energy in one C++ call), except for
the articulated object, whose plant steps in Python on the core's terms; on the
Python backend every part is Python.  The backends differ by round-off at each
evaluation (tests/model/test_compiled.py, test_compiled_step.py), and a trajectory
carries that round-off forward through 1000 steps and the Newton iterations of each.
Deviations are the largest over the run of ``|x_c(t) - x_p(t)|`` over the largest
``|x_p(t)|``, per series.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from coopctl.model.equilibrium import static_equilibrium
from coopctl.sim.plant import Plant, run
from tests.conftest import shipped

#: Per config, the largest deviation accepted, and what was measured (one BLAS thread,
#: the default kernel / OPENBLAS_CORETYPE=Prescott), largest series:
#: paper_rigid 1.1e-13 / 1.1e-13 (twist): the bound is the issue's 1e-12.
#: paper_flexible 1.0e-11 / 1.3e-11 (qd_e): the trajectory amplifies the
#: per-evaluation round-off (1e-15 to 1e-13).  Scaling the holding torque by
#: 1 + 1e-15 moves the Python backend's own trajectory by 1.0e-11, the same size, and
#: a random 1e-15 (relative) error in b_sys at each evaluation by 9.4e-12: 1e-12 is
#: below this run's round-off floor.  Bound 2e-10, 15 times the worst.
#: paper_articulated 1.8e-10 / 3.2e-10 (twist / qd_e): its plant steps in Python on
#: the core's terms, and this trajectory amplifies round-off most.  A random 1e-15
#: (relative) error in b_sys at each evaluation moves the Python backend's own
#: trajectory by 4.4e-9, and one of 3e-15 in Jdot qd (the size of the core's
#: three-pass arm terms' difference, tests/model/test_compiled.py) by 1.4e-9.  Bound
#: 5e-9, 15 times the worst measured and about that floor.
#: ur5_pair_beam (a joint PD about the hold, its first coordinate excited) 6.6e-11 /
#: 1.7e-10 (q_e): its arms' IK is damped Newton, whose stopping distance (up to 2.7e-12
#: a closure, tests/model/test_compiled_step.py) is a per-step difference the
#: trajectory carries; a 1e-15 error in b_sys moves it by 1.3e-11 only.  Bound 1e-9,
#: 6 times the worst.
TOL = {"paper_rigid": 1e-12, "paper_articulated": 5e-9, "paper_flexible": 2e-10,
       "ur5_pair_beam": 1e-9}
#: ur5_pair_beam: the excitation of its first coordinate and the joint PD gains.
EXCITE, KP, KD = 1e-5, 100.0, 10.0


def _trajectory(name: str, backend: str) -> dict[str, np.ndarray]:
    system = dataclasses.replace(shipped(name), backend=backend)
    tau_g, state = static_equilibrium(system, system.nominal_pose)
    q_e = state.q_e.copy()
    if system.n_elastic and hasattr(system.obj, "node_translation_shapes"):
        shapes = system.obj.node_translation_shapes[:, :, 0]
        q_e[0] += 0.005 / np.linalg.norm(shapes, axis=1).max()  # mode 1, 5 mm peak
    elif system.n_elastic:
        q_e[0] += EXCITE
    state = system.state_at(system.nominal_pose, None, q_e, None)
    amp = np.linspace(1.0, -1.0, system.n_actuated) * 5.0
    if name == "ur5_pair_beam":
        # Open loop the lifted beam falls away from its hold: a joint PD keeps it there.
        def actuated(parts: tuple[np.ndarray, ...]) -> np.ndarray:
            return np.concatenate([p[arm.actuated_indices]
                                   for p, arm in zip(parts, system.arms, strict=True)])

        q0 = actuated(state.arm_q)

        def torque(t: float, st: object) -> np.ndarray:
            q, qd = actuated(st.arm_q), actuated(st.arm_qd)  # type: ignore[attr-defined]
            return tau_g - KP * (q - q0) - KD * qd
    else:
        def torque(t: float, st: object) -> np.ndarray:
            return tau_g + amp * np.sin(np.pi * t / 0.5) ** 2 * np.sin(6 * np.pi * t)
    plant = Plant(system, state)
    return run(plant, torque, 1.0, 1e-3).arrays()


@pytest.mark.slow
@pytest.mark.parametrize("name", ["paper_rigid", "paper_articulated", "paper_flexible",
                                  "ur5_pair_beam"])
def test_the_plant_on_both_backends_follows_one_trajectory(name: str) -> None:
    """1 s at a 1 ms step from the held (excited) state, the same torques: the two
    trajectories agree to the stated bound in every series."""
    fast, ref = _trajectory(name, "compiled"), _trajectory(name, "python")
    assert fast["t"].shape == ref["t"].shape == (1001,)
    dev = {key: float(np.abs(fast[key] - ref[key]).max() / np.abs(ref[key]).max())
           for key in ("pose", "twist", "q_e", "qd_e") if ref[key].size}
    print(f"\n{name}: " + ", ".join(f"{k} {v:.2g}" for k, v in dev.items()))
    assert max(dev.values()) <= TOL[name], f"{name}: {dev}"
