"""The vibration energy of each of the object's modes, and the modes' names.

One definition for ``elastic.png`` (:mod:`coopctl.app.figures_elastic`) and the
recording (:mod:`coopctl.app.recording_series`).  The plant's elastic coordinates are
mass-normalised modes (unit modal mass), so the energy of mode j about the rest shape
``q_s`` is ``(omega_j^2 eta_j^2 + etadot_j^2) / 2`` with ``eta = V^T (q_e - q_s)``,
``V`` the eigenvectors of ``K_ee``; the modes' energies sum to the vibration energy
``(q_e - q_s)^T K_ee (q_e - q_s) / 2 + qd_e^T qd_e / 2``.  The shipped objects' ``K_ee``
is diagonal (off-diagonal terms 8e-16 of the largest diagonal one on paper_flexible,
2e-15 on ur5_pair_beam), so mode j is coordinate j: the modes are kept in the
coordinates' order (each eigenvector given to the coordinate it is largest on) and named
as the coordinates, ``q_0`` .. ``q_{N-1}`` (:func:`mode_name`); a ``K_ee`` whose
eigenvectors do not pick one coordinate each keeps them by ascending frequency.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coopctl.model.spatial import Array
from coopctl.model.system import CooperativeSystem

__all__ = ["ModalEnergies", "mode_name", "modal_energies"]


def mode_name(j: int) -> str:
    """Return the name of mode (elastic coordinate) ``j``, from 0: ``"q_<j>"``."""
    return f"q_{j}"


@dataclass(frozen=True)
class ModalEnergies:
    """The vibration energy split over the object's own modes.

    ``energy`` (K, N) [J]: each tick's energy of each mode (module docstring), its rows
    summing to the vibration energy; ``frequency`` (N,) [Hz]: the modes' own (free
    object, not the closed chain's), mode j's at index j (:func:`mode_name`).
    """

    energy: Array
    frequency: Array


def _in_coordinate_order(w2: Array, vec: Array) -> tuple[Array, Array]:
    """Return the eigenpairs reordered so eigenvector j is largest on coordinate j.

    Unchanged (ascending frequency) when the eigenvectors do not pick one coordinate
    each.
    """
    owner = np.argmax(np.abs(vec), axis=0)
    if np.array_equal(np.sort(owner), np.arange(owner.size)):
        order = np.argsort(owner)
        return w2[order], vec[:, order]
    return w2, vec


def modal_energies(system: CooperativeSystem, q_e: Array, qd_e: Array, rest: Array
                   ) -> ModalEnergies:
    """Split the vibration energy of ``q_e``, ``qd_e`` (K, N) about ``rest`` (K, N) by mode.

    An object without a fitting ``stiffness`` (N, N) (rigid, articulated) has no modes
    here: width 0.
    """
    stiffness = np.asarray(getattr(system.obj, "stiffness", np.zeros((0, 0))), dtype=float)
    n = q_e.shape[1]
    if n == 0 or stiffness.shape != (n, n):
        return ModalEnergies(np.zeros((q_e.shape[0], 0)), np.zeros(0))
    w2, vec = np.linalg.eigh(0.5 * (stiffness + stiffness.T))
    w2, vec = _in_coordinate_order(np.clip(w2, 0.0, None), vec)
    eta, eta_d = (q_e - rest) @ vec, qd_e @ vec
    return ModalEnergies(0.5 * (w2 * eta**2 + eta_d**2), np.sqrt(w2) / (2 * np.pi))
