"""Numba kernels of the gradient-deficient Kirchhoff-Love ANCF shell element.

Organised at the stress-resultant level (docs/architecture.md): per element and in-plane
Gauss point the kinematics give the membrane strain ε_m and the bending strain χ
(Li et al. Eqs. 16-19), a section model (material/) turns them into resultants
N, M and the 6x6 section moduli [[A, B], [B, D]], and the kernels here turn those
into element forces and tangents.  The layer count of a section therefore never
touches the 36x36 work.

Notation (per Gauss point):
    r_ξ, r_η, r_ξξ, r_ηη, r_ξη   mid-surface derivatives, r = Σ_t S_t X_t (Eq. 34)
    a3 = r_ξ × r_η, n = a3/|a3|  current normal
    curvilinear triples ordered (ξξ, ηη, ξη):
        ε^c = ½(g - G),  g = (r_ξ·r_ξ, r_η·r_η, r_ξ·r_η)          (Eq. 17)
        χ^c = B - b,     b = (r_ξξ·n, r_ηη·n, r_ξη·n)              (Eqs. 18-19)
    W (3x3): Voigt Cartesian component i = Σ_k W[i,k] (curvilinear k); it holds the
    T0ᵀ(·)T0 transformation of Eqs. 17-18 with engineering shear, computed once.
    ε(z) = ε_m + z χ, ε_m = W ε^c, χ = W χ^c.
Element coordinates X (12, 3): slot t = 3*node + kind (kind 0: r, 1: r_u, 2: r_v);
element vector index 3*t + l.  S_t already carries the slope scale a or b.
"""
import numpy as np
from numba import njit
from ..arrays import FloatArray, IntArray

__all__ = ["NGP_DERIVS", "SURFACE_SIZE", "elastic_section", "internal_force", "internal_force_and_tangent",
           "reference_quantities", "strains"]

NGP_DERIVS = 6  # value, ξ, η, ξξ, ξη, ηη

# table rows of the second derivatives in the curvilinear order (ξξ, ηη, ξη)
_SECOND = (3, 5, 4)


@njit(cache=True, inline="always")
def _cross(a, b, out):
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]


@njit(cache=True, inline="always")
def _gather(q, dofs, e, X):
    for t in range(12):
        for l in range(3):
            X[t, l] = q[dofs[e, 3 * t + l]]


@njit(cache=True, inline="always")
def _shape_at(tables, scale, e, g, S):
    for d in range(NGP_DERIVS):
        for t in range(12):
            S[d, t] = tables[g, d, t] * scale[e, t]


@njit(cache=True, inline="always")
def _derivs(S, X, R):
    """R[d] = Σ_t S[d, t] X[t] for d = 1..5 (R[0] unused)."""
    for d in range(1, NGP_DERIVS):
        for l in range(3):
            s = 0.0
            for t in range(12):
                s += S[d, t] * X[t, l]
            R[d, l] = s


@njit(cache=True, inline="always")
def _metric_curvature(R, n, gb):
    """gb[0:3] = g (ξξ, ηη, ξη), gb[3:6] = b; n = unit normal; returns |a3|."""
    a3 = np.empty(3)
    _cross(R[1], R[2], a3)
    na = np.sqrt(a3[0] ** 2 + a3[1] ** 2 + a3[2] ** 2)
    for l in range(3):
        n[l] = a3[l] / na
    gb[0] = R[1, 0] * R[1, 0] + R[1, 1] * R[1, 1] + R[1, 2] * R[1, 2]
    gb[1] = R[2, 0] * R[2, 0] + R[2, 1] * R[2, 1] + R[2, 2] * R[2, 2]
    gb[2] = R[1, 0] * R[2, 0] + R[1, 1] * R[2, 1] + R[1, 2] * R[2, 2]
    for k in range(3):
        d = _SECOND[k]
        gb[3 + k] = R[d, 0] * n[0] + R[d, 1] * n[1] + R[d, 2] * n[2]
    return na


@njit(cache=True, inline="always")
def _surface_work():
    """Work arrays of the per-Gauss-point surface evaluation: the element's coordinates X
    (12, 3), the shape functions S and the position's derivatives R (both per derivative),
    the unit normal n and the metric and curvature gb."""
    return np.empty((12, 3)), np.empty((NGP_DERIVS, 12)), np.zeros((NGP_DERIVS, 3)), np.empty(3), np.empty(6)


@njit(cache=True, inline="always")
def _surface_at(tables, scale, e, g, X, S, R, n, gb):
    """At Gauss point g of element e (X its coordinates): S, R, n and gb (g_αβ, b_αβ,
    Eqs. 14-19); returns |r_ξ × r_η|."""
    _shape_at(tables, scale, e, g, S)
    _derivs(S, X, R)
    return _metric_curvature(R, n, gb)


@njit(cache=True)
def reference_quantities(X0_all: FloatArray, dofs: IntArray, tables: FloatArray, weights: FloatArray,
                         scale: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Reference metric/curvature, transformation W and area weight per (element, gp).

    X0_all: reference coordinates (local numbering), dofs (ne, 36).
    Returns ref_gb (ne, ngp, 6): G and B; W (ne, ngp, 3, 3); dA (ne, ngp) = |G1×G2| w
    (the area element D of Eq. 39 times the Gauss weight).
    """
    ne = dofs.shape[0]
    ngp = tables.shape[0]
    ref_gb = np.zeros((ne, ngp, 6))
    W = np.zeros((ne, ngp, 3, 3))
    dA = np.zeros((ne, ngp))
    X, S, R, n, gb = _surface_work()
    for e in range(ne):
        _gather(X0_all, dofs, e, X)
        for g in range(ngp):
            na = _surface_at(tables, scale, e, g, X, S, R, n, gb)
            for k in range(6):
                ref_gb[e, g, k] = gb[k]
            dA[e, g] = na * weights[g]
            # local Cartesian frame (Eq. 5): e1 along G1, e3 = N, e2 = e3 × e1
            l1 = np.sqrt(gb[0])
            e1 = R[1] / l1
            e2 = np.empty(3)
            _cross(n, e1, e2)
            # J[i, a] = G_a · e_i ; T0 = J^-1 (Eq. 11)
            J00 = R[1, 0] * e1[0] + R[1, 1] * e1[1] + R[1, 2] * e1[2]
            J01 = R[2, 0] * e1[0] + R[2, 1] * e1[1] + R[2, 2] * e1[2]
            J10 = R[1, 0] * e2[0] + R[1, 1] * e2[1] + R[1, 2] * e2[2]
            J11 = R[2, 0] * e2[0] + R[2, 1] * e2[1] + R[2, 2] * e2[2]
            det = J00 * J11 - J01 * J10
            T00 = J11 / det
            T01 = -J01 / det
            T10 = -J10 / det
            T11 = J00 / det
            # ε_ij = Σ_ab T0[a,i] T0[b,j] ε^c_ab, Voigt (11, 22, 2·12)
            W[e, g, 0, 0] = T00 * T00
            W[e, g, 0, 1] = T10 * T10
            W[e, g, 0, 2] = 2.0 * T00 * T10
            W[e, g, 1, 0] = T01 * T01
            W[e, g, 1, 1] = T11 * T11
            W[e, g, 1, 2] = 2.0 * T01 * T11
            W[e, g, 2, 0] = 2.0 * T00 * T01
            W[e, g, 2, 1] = 2.0 * T10 * T11
            W[e, g, 2, 2] = 2.0 * (T00 * T11 + T01 * T10)
    return ref_gb, W, dA


# per (element, gp) surface cache: r_ξ .. r_ηη (rows 1..5 of R, 15 values), n (3), |a3| (1)
SURFACE_SIZE = 19


@njit(cache=True, inline="always")
def _gather_scaled(q, dofs, scale, e, Xs):
    """Xs[t] = scale_t X_t: the element's coordinates times their slope scale, so that
    S_t X_t = table_t Xs_t (the scale applied once per coordinate, not per point)."""
    for t in range(12):
        st = scale[e, t]
        for l in range(3):
            Xs[t, l] = st * q[dofs[e, 3 * t + l]]


@njit(cache=True, inline="always")
def _contravariant_resultants(stress, W, e, g):
    """Ñ_k = Σ_i N_i W[i,k], M̃_k = Σ_i M_i W[i,k]: resultants on the curvilinear triples."""
    Nt0 = Nt1 = Nt2 = Mt0 = Mt1 = Mt2 = 0.0
    for i in range(3):
        Nt0 += stress[e, g, i] * W[e, g, i, 0]
        Nt1 += stress[e, g, i] * W[e, g, i, 1]
        Nt2 += stress[e, g, i] * W[e, g, i, 2]
        Mt0 += stress[e, g, 3 + i] * W[e, g, i, 0]
        Mt1 += stress[e, g, 3 + i] * W[e, g, i, 1]
        Mt2 += stress[e, g, 3 + i] * W[e, g, i, 2]
    return Nt0, Nt1, Nt2, Mt0, Mt1, Mt2


@njit(cache=True, inline="always")
def _curvature_vector(c0, c1, c2, R, n, na):
    """ρ = c0 r_ξξ + c1 r_ηη + c2 r_ξη (R rows 3: ξξ, 4: ξη, 5: ηη), ρ·n and the part of
    ρ/|a3| across the normal, h = (I - nnᵀ)ρ/|a3| (the bending terms' vector)."""
    px = c0 * R[3, 0] + c1 * R[5, 0] + c2 * R[4, 0]
    py = c0 * R[3, 1] + c1 * R[5, 1] + c2 * R[4, 1]
    pz = c0 * R[3, 2] + c1 * R[5, 2] + c2 * R[4, 2]
    rn = px * n[0] + py * n[1] + pz * n[2]
    return px, py, pz, rn, (px - rn * n[0]) / na, (py - rn * n[1]) / na, (pz - rn * n[2]) / na


@njit(cache=True, inline="always")
def _add_point_force(tables, g, R, n, w, Nt0, Nt1, Nt2, Mt0, Mt1, Mt2, hx, hy, hz, F):
    """F_t += Σ_d S_t,d V_d at Gauss point g (unscaled tables; F (12, 3)): V_ξ, V_η from the
    membrane resultants and r_η × h̃, h̃ × r_ξ (the normal's variation), V_kk = -M̃_k n
    (the derivative of the point's virtual work with respect to r_d)."""
    v1x = w * (Nt0 * R[1, 0] + 0.5 * Nt2 * R[2, 0] - (R[2, 1] * hz - R[2, 2] * hy))
    v1y = w * (Nt0 * R[1, 1] + 0.5 * Nt2 * R[2, 1] - (R[2, 2] * hx - R[2, 0] * hz))
    v1z = w * (Nt0 * R[1, 2] + 0.5 * Nt2 * R[2, 2] - (R[2, 0] * hy - R[2, 1] * hx))
    v2x = w * (Nt1 * R[2, 0] + 0.5 * Nt2 * R[1, 0] - (hy * R[1, 2] - hz * R[1, 1]))
    v2y = w * (Nt1 * R[2, 1] + 0.5 * Nt2 * R[1, 1] - (hz * R[1, 0] - hx * R[1, 2]))
    v2z = w * (Nt1 * R[2, 2] + 0.5 * Nt2 * R[1, 2] - (hx * R[1, 1] - hy * R[1, 0]))
    m0 = -w * Mt0
    m1 = -w * Mt1
    m2 = -w * Mt2
    for t in range(12):
        s1 = tables[g, 1, t]
        s2 = tables[g, 2, t]
        sb = m0 * tables[g, 3, t] + m2 * tables[g, 4, t] + m1 * tables[g, 5, t]
        F[t, 0] += s1 * v1x + s2 * v2x + sb * n[0]
        F[t, 1] += s1 * v1y + s2 * v2y + sb * n[1]
        F[t, 2] += s1 * v1z + s2 * v2z + sb * n[2]


@njit(cache=True, inline="always")
def _store_force(scale, e, F, Fe):
    """Fe[e] = the element force of the scaled coordinates F (12, 3), back in X."""
    for t in range(12):
        st = scale[e, t]
        for l in range(3):
            Fe[e, 3 * t + l] = st * F[t, l]


@njit(cache=True)
def strains(q: FloatArray, dofs: IntArray, tables: FloatArray, scale: FloatArray, ref_gb: FloatArray, W: FloatArray,
            out: FloatArray, surface: FloatArray) -> None:
    """Generalised strains per (element, gp): out[..., 0:3] = ε_m, out[..., 3:6] = χ.

    surface (ne, ngp, SURFACE_SIZE) receives the mid-surface derivatives, the normal and
    |a3| at q, which the internal forces at the same q reuse (internal_force) instead of
    gathering and differentiating again.  Written out in scalars (the residual's hot
    path, issue "fast stepping": 2.3x the loop over _surface_at), the slope scale applied
    once per element coordinate instead of once per shape function and point."""
    ne = dofs.shape[0]
    ngp = tables.shape[0]
    Xs = np.empty((12, 3))
    for e in range(ne):
        _gather_scaled(q, dofs, scale, e, Xs)
        for g in range(ngp):
            # r_ξ, r_η, r_ξξ, r_ξη, r_ηη (table rows 1..5)
            r1x = r1y = r1z = r2x = r2y = r2z = 0.0
            r3x = r3y = r3z = r4x = r4y = r4z = r5x = r5y = r5z = 0.0
            for t in range(12):
                x0 = Xs[t, 0]; x1 = Xs[t, 1]; x2 = Xs[t, 2]
                a = tables[g, 1, t]; r1x += a * x0; r1y += a * x1; r1z += a * x2
                a = tables[g, 2, t]; r2x += a * x0; r2y += a * x1; r2z += a * x2
                a = tables[g, 3, t]; r3x += a * x0; r3y += a * x1; r3z += a * x2
                a = tables[g, 4, t]; r4x += a * x0; r4y += a * x1; r4z += a * x2
                a = tables[g, 5, t]; r5x += a * x0; r5y += a * x1; r5z += a * x2
            a0 = r1y * r2z - r1z * r2y
            a1 = r1z * r2x - r1x * r2z
            a2 = r1x * r2y - r1y * r2x
            na = np.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
            n0 = a0 / na; n1 = a1 / na; n2 = a2 / na
            sf = surface[e, g]
            sf[0] = r1x; sf[1] = r1y; sf[2] = r1z
            sf[3] = r2x; sf[4] = r2y; sf[5] = r2z
            sf[6] = r3x; sf[7] = r3y; sf[8] = r3z
            sf[9] = r4x; sf[10] = r4y; sf[11] = r4z
            sf[12] = r5x; sf[13] = r5y; sf[14] = r5z
            sf[15] = n0; sf[16] = n1; sf[17] = n2
            sf[18] = na
            rg = ref_gb[e, g]
            # ε^c = ½(g - G), χ^c = B - b in the order (ξξ, ηη, ξη)
            d0 = 0.5 * (r1x * r1x + r1y * r1y + r1z * r1z - rg[0])
            d1 = 0.5 * (r2x * r2x + r2y * r2y + r2z * r2z - rg[1])
            d2 = 0.5 * (r1x * r2x + r1y * r2y + r1z * r2z - rg[2])
            k0 = rg[3] - (r3x * n0 + r3y * n1 + r3z * n2)
            k1 = rg[4] - (r5x * n0 + r5y * n1 + r5z * n2)
            k2 = rg[5] - (r4x * n0 + r4y * n1 + r4z * n2)
            Wg = W[e, g]
            for i in range(3):
                out[e, g, i] = Wg[i, 0] * d0 + Wg[i, 1] * d1 + Wg[i, 2] * d2
                out[e, g, 3 + i] = Wg[i, 0] * k0 + Wg[i, 1] * k1 + Wg[i, 2] * k2



@njit(cache=True)
def internal_force(surface: FloatArray, tables: FloatArray, scale: FloatArray, W: FloatArray, dA: FloatArray,
                   stress: FloatArray, Fe: FloatArray) -> None:
    """Element internal forces Fe (ne, 36) from resultants stress (ne, ngp, 6) = (N, M),
    at the state whose mid-surface derivatives `strains` left in surface.

    F = Σ_gp (B_mᵀ N + B_bᵀ M) dA  (Li et al. Eqs. 39-41 at the resultant level), written
    as F_t = Σ_d S_t,d V_d (_add_point_force, as internal_force_and_tangent does): five
    3-vectors per point contracted with the shape functions' derivatives, the slope scale
    applied once per element (3.6x the B-matrix form this replaced)."""
    ne = surface.shape[0]
    ngp = tables.shape[0]
    F = np.empty((12, 3))
    R = np.zeros((6, 3))
    n = np.empty(3)
    for e in range(ne):
        F[:, :] = 0.0
        for g in range(ngp):
            sf = surface[e, g]
            for d in range(5):
                for l in range(3):
                    R[d + 1, l] = sf[3 * d + l]
            for l in range(3):
                n[l] = sf[15 + l]
            na = sf[18]
            Nt0, Nt1, Nt2, Mt0, Mt1, Mt2 = _contravariant_resultants(stress, W, e, g)
            _, _, _, _, hx, hy, hz = _curvature_vector(Mt0, Mt1, Mt2, R, n, na)
            _add_point_force(tables, g, R, n, dA[e, g], Nt0, Nt1, Nt2, Mt0, Mt1, Mt2, hx, hy, hz, F)
        _store_force(scale, e, F, Fe)


@njit(cache=True)
def internal_force_and_tangent(q: FloatArray, dofs: IntArray, tables: FloatArray, scale: FloatArray, W: FloatArray,
                               dA: FloatArray, stress: FloatArray, moduli: FloatArray, Fe: FloatArray, Ke: FloatArray,
                               symmetric: bool = True) -> None:
    """Forces Fe (ne, 36) and analytic tangents Ke (ne, 36, 36).

    K = Σ_gp [Bᵀ D6 B + G_m(N) + G_b(M)] dA with the section moduli D6 = [[A, B], [B, D]]
    (moduli (ne, ngp, 6, 6); for a layered section the consistent elasto-plastic
    moduli integrated through the thickness, Li et al. Eqs. 76-84) and both geometric
    terms: membrane G_m and the second derivative of the normal in G_b.

    Evaluated per point in the space of the surface derivatives d = (r_ξ, r_η, r_ξξ,
    r_ξη, r_ηη) (15 unknowns): B = G (S ⊗ I3) with G = ∂(ε_m, χ)/∂d (6 x 15), and every
    term of the point's Hessian is a 15 x 15 matrix H = w GᵀD6G + (membrane: Ñ_k times
    the metric's second derivatives) + (bending: -∂²(ρ·n)/∂d², ρ = Σ M̃_k r_kk, from
    ∂a3/∂r_ξ = -[r_η]×, ∂a3/∂r_η = [r_ξ]×), contracted once, K += (S ⊗ I3)ᵀ H (S ⊗ I3).
    (1.5x the B-matrix form with the 36 x 36 geometric terms built pair by pair.)  The
    slope scale is applied to the element's coordinates before and to F, K after.
    symmetric=False for unsymmetric moduli (the approximate Gerstmayr return): K is then
    contracted in full instead of its upper block triangle.
    """
    ne = dofs.shape[0]
    ngp = tables.shape[0]
    Xs = np.empty((12, 3))
    R = np.empty((6, 3))
    n = np.empty(3)
    G = np.empty((6, 15))
    DG = np.empty((6, 15))
    H = np.empty((15, 15))
    T = np.empty((15, 36))
    F = np.empty((12, 3))
    K = np.empty((36, 36))
    Xa = np.empty((2, 3, 3))
    Na = np.empty((2, 3, 3))
    Hg = np.empty((3, 3))
    HX = np.empty((3, 3))
    for e in range(ne):
        _gather_scaled(q, dofs, scale, e, Xs)
        F[:, :] = 0.0
        K[:, :] = 0.0
        for g in range(ngp):
            for d in range(1, 6):
                for l in range(3):
                    s = 0.0
                    for t in range(12):
                        s += tables[g, d, t] * Xs[t, l]
                    R[d, l] = s
            a0 = R[1, 1] * R[2, 2] - R[1, 2] * R[2, 1]
            a1 = R[1, 2] * R[2, 0] - R[1, 0] * R[2, 2]
            a2 = R[1, 0] * R[2, 1] - R[1, 1] * R[2, 0]
            na = np.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
            n[0] = a0 / na
            n[1] = a1 / na
            n[2] = a2 / na
            w = dA[e, g]
            Nt0, Nt1, Nt2, Mt0, Mt1, Mt2 = _contravariant_resultants(stress, W, e, g)
            # ρ = Σ M̃_k r_kk, h̃ = (I - nnᵀ)ρ/|a3|
            px, py, pz, rn, hx, hy, hz = _curvature_vector(Mt0, Mt1, Mt2, R, n, na)
            _add_point_force(tables, g, R, n, w, Nt0, Nt1, Nt2, Mt0, Mt1, Mt2, hx, hy, hz, F)
            # --- G: ∂(ε_m, χ)/∂(r_ξ, r_η, r_ξξ, r_ξη, r_ηη) (6 x 15) ---
            for i in range(3):
                w0 = W[e, g, i, 0]
                w1 = W[e, g, i, 1]
                w2 = W[e, g, i, 2]
                _, _, _, _, gx, gy, gz = _curvature_vector(w0, w1, w2, R, n, na)    # h_i of χ_i
                for l in range(3):
                    G[i, l] = w0 * R[1, l] + 0.5 * w2 * R[2, l]
                    G[i, 3 + l] = w1 * R[2, l] + 0.5 * w2 * R[1, l]
                    G[i, 6 + l] = 0.0
                    G[i, 9 + l] = 0.0
                    G[i, 12 + l] = 0.0
                    G[3 + i, 6 + l] = -w0 * n[l]
                    G[3 + i, 9 + l] = -w2 * n[l]
                    G[3 + i, 12 + l] = -w1 * n[l]
                # -(r_η × h_i), -(h_i × r_ξ)
                G[3 + i, 0] = -(R[2, 1] * gz - R[2, 2] * gy)
                G[3 + i, 1] = -(R[2, 2] * gx - R[2, 0] * gz)
                G[3 + i, 2] = -(R[2, 0] * gy - R[2, 1] * gx)
                G[3 + i, 3] = -(gy * R[1, 2] - gz * R[1, 1])
                G[3 + i, 4] = -(gz * R[1, 0] - gx * R[1, 2])
                G[3 + i, 5] = -(gx * R[1, 1] - gy * R[1, 0])
            for i in range(6):
                d0 = w * moduli[e, g, i, 0]
                d1 = w * moduli[e, g, i, 1]
                d2 = w * moduli[e, g, i, 2]
                d3 = w * moduli[e, g, i, 3]
                d4 = w * moduli[e, g, i, 4]
                d5 = w * moduli[e, g, i, 5]
                for c in range(15):
                    DG[i, c] = d0 * G[0, c] + d1 * G[1, c] + d2 * G[2, c] + d3 * G[3, c] + d4 * G[4, c] + d5 * G[5, c]
            for a in range(15):
                g0 = G[0, a]
                g1 = G[1, a]
                g2 = G[2, a]
                g3 = G[3, a]
                g4 = G[4, a]
                g5 = G[5, a]
                for b in range(15):
                    H[a, b] = g0 * DG[0, b] + g1 * DG[1, b] + g2 * DG[2, b] + g3 * DG[3, b] + g4 * DG[4, b] + g5 * DG[5, b]
            # --- membrane geometric: Σ Ñ_k ∂²ε^c_k ---
            for l in range(3):
                H[l, l] += w * Nt0
                H[3 + l, 3 + l] += w * Nt1
                H[l, 3 + l] += 0.5 * w * Nt2
                H[3 + l, l] += 0.5 * w * Nt2
            # --- bending geometric: -∂²(ρ·n) ---
            # ∂a3/∂r_ξ = -[r_η]×, ∂a3/∂r_η = [r_ξ]×
            for al in range(2):
                sg = -1.0 if al == 0 else 1.0
                v0 = sg * R[2 - al, 0]
                v1 = sg * R[2 - al, 1]
                v2 = sg * R[2 - al, 2]
                Xa[al, 0, 0] = 0.0
                Xa[al, 0, 1] = -v2
                Xa[al, 0, 2] = v1
                Xa[al, 1, 0] = v2
                Xa[al, 1, 1] = 0.0
                Xa[al, 1, 2] = -v0
                Xa[al, 2, 0] = -v1
                Xa[al, 2, 1] = v0
                Xa[al, 2, 2] = 0.0
                # ∂n/∂r_α = (I - nnᵀ) Xa / |a3|
                for b in range(3):
                    nx = n[0] * Xa[al, 0, b] + n[1] * Xa[al, 1, b] + n[2] * Xa[al, 2, b]
                    for a in range(3):
                        Na[al, a, b] = (Xa[al, a, b] - n[a] * nx) / na
            inv2 = 1.0 / (na * na)
            rho = (px, py, pz)
            for a in range(3):
                for b in range(3):
                    Hg[a, b] = -inv2 * (rho[a] * n[b] + n[a] * rho[b] - 3.0 * rn * n[a] * n[b])
                Hg[a, a] -= inv2 * rn
            for be in range(2):
                for a in range(3):
                    for b in range(3):
                        HX[a, b] = Hg[a, 0] * Xa[be, 0, b] + Hg[a, 1] * Xa[be, 1, b] + Hg[a, 2] * Xa[be, 2, b]
                for al in range(2):
                    for a in range(3):
                        for b in range(3):
                            H[3 * al + a, 3 * be + b] -= w * (Xa[al, 0, a] * HX[0, b] + Xa[al, 1, a] * HX[1, b]
                                                                + Xa[al, 2, a] * HX[2, b])
            # r_kk blocks (2: ξξ ↔ M̃0, 3: ξη ↔ M̃2, 4: ηη ↔ M̃1) against r_ξ, r_η
            for kb in range(3):
                mk = Mt0 if kb == 0 else (Mt2 if kb == 1 else Mt1)
                for al in range(2):
                    for a in range(3):
                        for b in range(3):
                            v = w * mk * Na[al, a, b]
                            H[6 + 3 * kb + a, 3 * al + b] -= v
                            H[3 * al + b, 6 + 3 * kb + a] -= v
            # h̃ · (δr_ξ × δr_η): +[h̃]× in (ξ, η), its transpose in (η, ξ)
            for a, b, v in ((0, 4, -hz), (0, 5, hy), (1, 3, hz), (1, 5, -hx), (2, 3, -hy), (2, 4, hx)):
                H[a, b] += w * v
                H[b, a] += w * v
            # --- K += (S ⊗ I3)ᵀ H (S ⊗ I3) ---
            for s_ in range(12):
                c0 = tables[g, 1, s_]
                c1 = tables[g, 2, s_]
                c2 = tables[g, 3, s_]
                c3 = tables[g, 4, s_]
                c4 = tables[g, 5, s_]
                for r in range(15):
                    for b in range(3):
                        T[r, 3 * s_ + b] = (c0 * H[r, b] + c1 * H[r, 3 + b] + c2 * H[r, 6 + b] + c3 * H[r, 9 + b]
                                            + c4 * H[r, 12 + b])
            for t in range(12):
                j0 = 3 * t if symmetric else 0
                c0 = tables[g, 1, t]
                c1 = tables[g, 2, t]
                c2 = tables[g, 3, t]
                c3 = tables[g, 4, t]
                c4 = tables[g, 5, t]
                for a in range(3):
                    row = 3 * t + a
                    for j in range(j0, 36):
                        K[row, j] += (c0 * T[a, j] + c1 * T[3 + a, j] + c2 * T[6 + a, j] + c3 * T[9 + a, j]
                                      + c4 * T[12 + a, j])
        _store_force(scale, e, F, Fe)
        for j in range(36):
            sj = scale[e, j // 3]
            for k in range(36):
                Ke[e, j, k] = sj * scale[e, k // 3] * K[j, k]
        if symmetric:
            for t in range(12):
                for a in range(3):
                    j = 3 * t + a
                    for k in range(3 * t):
                        Ke[e, j, k] = Ke[e, k, j]


@njit(cache=True)
def elastic_section(eps: FloatArray, moduli: FloatArray, stress: FloatArray) -> None:
    """Linear resultants: stress = moduli @ eps per (element, gp) (Li et al. Eq. 40)."""
    ne, ngp = eps.shape[0], eps.shape[1]
    for e in range(ne):
        for g in range(ngp):
            for i in range(6):
                s = 0.0
                for k in range(6):
                    s += moduli[e, g, i, k] * eps[e, g, k]
                stress[e, g, i] = s
