"""Constant consistent mass and body-force integrals of the ANCF shell (Li et al. Eq. 90).

M_e = ∫ ρ h Sᵀ S dA and f_e = ∫ ρ h Sᵀ g dA over the reference mid-surface, with S the
12 scalar shape functions (the 36x36 mass is m ⊗ I3 in the element ordering 3t + l).
A 4 x 4 Gauss rule integrates the products of the incomplete quartic exactly on
rectangular elements (degree <= 3 in each parameter per function, 6 per product).
Computed once per run.
"""
import numpy as np

from . import shape
from .shell_kernels import reference_quantities

MASS_POINTS = 4


def mass_and_weight(X0, dofs, scale, density_times_thickness):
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
