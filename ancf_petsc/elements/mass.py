"""Constant consistent mass and body-force integrals of the ANCF shell (Li et al. Eq. 90).

M_e = ∫ ρ h Sᵀ S dA and f_e = ∫ ρ h Sᵀ g dA over the reference mid-surface, with S the
12 scalar shape functions (the 36x36 mass is m ⊗ I3 in the element ordering 3t + l).
A 4 x 4 Gauss rule integrates the products of the incomplete quartic exactly on
rectangular elements (degree <= 3 in each parameter per function, 6 per product).
Computed once per run.
"""
import numpy as np
from numba import njit
from ..arrays import FloatArray, IntArray

from . import shape
from .shell_kernels import reference_quantities

__all__ = ["MASS_POINTS", "angular_momentum", "mass_and_weight"]

MASS_POINTS = 4


def mass_and_weight(X0: FloatArray, dofs: IntArray, scale: FloatArray,
                    density_times_thickness: FloatArray | float) -> tuple[FloatArray, FloatArray]:
    """(m (ne, 12, 12), w (ne, 12)): ∫ ρh S_t S_s dA and ∫ ρh S_t dA per element."""
    _, wts, tab = shape.gauss_tables(MASS_POINTS)
    ne = dofs.shape[0]
    sc = np.ascontiguousarray(np.broadcast_to(scale, (ne, 12)))
    _, _, dA = reference_quantities(X0, dofs, np.ascontiguousarray(tab), wts, sc)
    S = tab[None, :, 0, :] * sc[:, None, :]                 # (ne, ngp, 12)
    rho_h_dA = density_times_thickness * dA                 # (ne, ngp)
    m = np.einsum("eg,egt,egs->ets", rho_h_dA, S, S)
    w = np.einsum("eg,egt->et", rho_h_dA, S)
    return m, w


@njit(cache=True)
def angular_momentum(q: FloatArray, qd: FloatArray, dofs: IntArray, m: FloatArray) -> FloatArray:
    """Σ_e Σ_ts m_ts X_t × Ẋ_s about the origin (3,): ∫ρh r × ṙ dA of the elements with
    coordinates q, velocities qd (local arrays) and element masses m (ne, 12, 12) (a
    kernel: the §5.5 probes ask for it at every step)."""
    L0 = L1 = L2 = 0.0
    for e in range(dofs.shape[0]):
        for t in range(12):
            x0 = q[dofs[e, 3 * t]]
            x1 = q[dofs[e, 3 * t + 1]]
            x2 = q[dofs[e, 3 * t + 2]]
            p0 = p1 = p2 = 0.0
            for s in range(12):
                c = m[e, t, s]
                p0 += c * qd[dofs[e, 3 * s]]
                p1 += c * qd[dofs[e, 3 * s + 1]]
                p2 += c * qd[dofs[e, 3 * s + 2]]
            L0 += x1 * p2 - x2 * p1
            L1 += x2 * p0 - x0 * p2
            L2 += x0 * p1 - x1 * p0
    return np.array([L0, L1, L2])
