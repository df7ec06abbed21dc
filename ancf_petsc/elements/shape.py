"""Shape functions of the 4-node, 36-coordinate gradient-deficient ANCF plate.

Dmitrochenko & Pogorelov (2003), used by Li et al. (2021) Eqs. (2)-(3): per node the
position r and the slopes r_x, r_y; 12 scalar functions S_1..S_12 spanning the
incomplete quartic {1, ξ, η, ξ², ξη, η², ξ³, ξ²η, ξη², η³, ξ³η, ξη³} of the
Adini-Clough-Melosh rectangle.

We obtain the coefficients by imposing the nodal (Hermite) interpolation conditions
on that 12-monomial space, which defines the functions uniquely; the tests compare
them with the factored [0,1]^2 forms of refs/ancf_plate_shape_functions.md.
Canonical form: element sides a = b = 1 in ξ, η ∈ [0, 1]; an element of parameter
size (a, b) scales the functions of the slope coordinates by a resp. b.
"""
import numpy as np
from ..arrays import Array, FloatArray

__all__ = ["COEFFICIENTS", "DERIVATIVES", "MONOMIALS", "NODES", "evaluate", "gauss_legendre_01",
           "gauss_tables", "slope_scales"]

# exponents (i, j) of ξ^i η^j
MONOMIALS = np.array([(0, 0), (1, 0), (0, 1), (2, 0), (1, 1), (0, 2),
                      (3, 0), (2, 1), (1, 2), (0, 3), (3, 1), (1, 3)], dtype=np.int64)
# node order (ξ, η): 1 = (0,0), 2 = (1,0), 3 = (1,1), 4 = (0,1)
NODES = np.array([(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)])

# derivative orders (dξ, dη) of the six tables returned by evaluate():
# value, ∂ξ, ∂η, ∂ξξ, ∂ξη, ∂ηη
DERIVATIVES = ((0, 0), (1, 0), (0, 1), (2, 0), (1, 1), (0, 2))


def _monomial_table(xi, eta, dxi, deta):
    """Values of ∂^(dxi+deta)/∂ξ^dxi ∂η^deta of each monomial at (xi, eta)."""
    out = np.zeros(len(MONOMIALS))
    for k, (i, j) in enumerate(MONOMIALS):
        if i < dxi or j < deta:
            continue
        ci = np.prod(np.arange(i, i - dxi, -1)) if dxi else 1.0
        cj = np.prod(np.arange(j, j - deta, -1)) if deta else 1.0
        out[k] = ci * cj * xi ** (i - dxi) * eta ** (j - deta)
    return out


def _coefficients():
    """12x12 matrix C with S_t(ξ,η) = Σ_k C[t,k] m_k(ξ,η) (canonical, a = b = 1)."""
    # rows of V: the 12 nodal functionals (value, ∂ξ, ∂η at each node) applied to monomials
    V = np.array([_monomial_table(x, y, dx, dy)
                  for (x, y) in NODES for (dx, dy) in ((0, 0), (1, 0), (0, 1))])
    # Kronecker property: functional_s(S_t) = δ_st  ->  V C^T = I
    return np.linalg.solve(V, np.eye(12)).T


COEFFICIENTS = _coefficients()


def evaluate(xi: Array | float, eta: Array | float) -> FloatArray:
    """Shape-function tables at one point: array (6, 12) in DERIVATIVES order."""
    return np.array([COEFFICIENTS @ _monomial_table(xi, eta, dx, dy) for (dx, dy) in DERIVATIVES])


def slope_scales(a: float, b: float) -> FloatArray:
    """Factors that turn canonical functions into those of an element of size (a, b).

    The element's slope coordinates are derivatives with respect to the patch
    parameters u, v (shared between neighbours); ξ = (u - u0)/a, so r_ξ = a r_u.
    """
    return np.tile(np.array([1.0, a, b]), 4)


def gauss_legendre_01(n: int) -> tuple[FloatArray, FloatArray]:
    """Gauss-Legendre points and weights on [0, 1]."""
    x, w = np.polynomial.legendre.leggauss(n)
    return 0.5 * (x + 1.0), 0.5 * w


def gauss_tables(n: int) -> tuple[FloatArray, FloatArray, FloatArray]:
    """In-plane n x n rule: points (n², 2), weights (n²,), shape tables (n², 6, 12)."""
    x, w = gauss_legendre_01(n)
    pts = np.array([(xi, eta) for eta in x for xi in x])
    wts = np.array([wx * wy for wy in w for wx in w])
    tables = np.array([evaluate(xi, eta) for xi, eta in pts])
    return pts, wts, tables
