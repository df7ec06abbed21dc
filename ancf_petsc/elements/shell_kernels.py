"""Numba kernels of the gradient-deficient Kirchhoff-Love ANCF shell element.

Organised at the stress-resultant level (DESIGN.md §2): per element and in-plane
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
def reference_quantities(X0_all, dofs, tables, weights, scale):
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


@njit(cache=True)
def strains(q, dofs, tables, scale, ref_gb, W, out, surface):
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
        # coordinates times their slope scale: S_t X_t = table_t (scale_t X_t)
        for t in range(12):
            st = scale[e, t]
            for l in range(3):
                Xs[t, l] = st * q[dofs[e, 3 * t + l]]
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
def _add_gp_force(S, R, n, na, Nt0, Nt1, Nt2, Mt0, Mt1, Mt2, w, Fe, e, rho, h, c1, c2, st):
    """Fe[e] += w (B_mᵀN + B_bᵀM) at one Gauss point; leaves h̃ = (I - nnᵀ)ρ/|a3| in h and
    s̃_t = Σ_k M̃_k S_t,kk in st (the bending tangent needs both)."""
    # ρ = Σ_k M̃_k r_kk
    for l in range(3):
        rho[l] = Mt0 * R[3, l] + Mt1 * R[5, l] + Mt2 * R[4, l]
    rn = rho[0] * n[0] + rho[1] * n[1] + rho[2] * n[2]
    for l in range(3):
        h[l] = (rho[l] - rn * n[l]) / na
    _cross(R[2], h, c1)  # r_η × h̃
    _cross(h, R[1], c2)  # h̃ × r_ξ
    for t in range(12):
        sx = S[1, t]
        sy = S[2, t]
        st[t] = Mt0 * S[3, t] + Mt1 * S[5, t] + Mt2 * S[4, t]
        for l in range(3):
            fm = Nt0 * sx * R[1, l] + Nt1 * sy * R[2, l] + 0.5 * Nt2 * (sx * R[2, l] + sy * R[1, l])
            fb = st[t] * n[l] + sx * c1[l] + sy * c2[l]
            Fe[e, 3 * t + l] += w * (fm - fb)


@njit(cache=True)
def internal_force(surface, tables, scale, W, dA, stress, Fe):
    """Element internal forces Fe (ne, 36) from resultants stress (ne, ngp, 6) = (N, M),
    at the state whose mid-surface derivatives `strains` left in surface.

    F = Σ_gp (B_mᵀ N + B_bᵀ M) dA  (Li et al. Eqs. 39-41 at the resultant level), written
    as F_t = Σ_d S_t,d V_d: per point five 3-vectors V_d (the derivative of the point's
    virtual work with respect to r_d) contracted with the shape functions' derivatives,
    the slope scale applied once per element (3.6x the B-matrix loop of
    internal_force_and_tangent, which keeps that form for the tangent)."""
    ne = surface.shape[0]
    ngp = tables.shape[0]
    F = np.empty((12, 3))
    for e in range(ne):
        F[:, :] = 0.0
        for g in range(ngp):
            sf = surface[e, g]
            r1x = sf[0]; r1y = sf[1]; r1z = sf[2]
            r2x = sf[3]; r2y = sf[4]; r2z = sf[5]
            n0 = sf[15]; n1 = sf[16]; n2 = sf[17]
            na = sf[18]
            Wg = W[e, g]
            sg = stress[e, g]
            Nt0 = sg[0] * Wg[0, 0] + sg[1] * Wg[1, 0] + sg[2] * Wg[2, 0]
            Nt1 = sg[0] * Wg[0, 1] + sg[1] * Wg[1, 1] + sg[2] * Wg[2, 1]
            Nt2 = sg[0] * Wg[0, 2] + sg[1] * Wg[1, 2] + sg[2] * Wg[2, 2]
            Mt0 = sg[3] * Wg[0, 0] + sg[4] * Wg[1, 0] + sg[5] * Wg[2, 0]
            Mt1 = sg[3] * Wg[0, 1] + sg[4] * Wg[1, 1] + sg[5] * Wg[2, 1]
            Mt2 = sg[3] * Wg[0, 2] + sg[4] * Wg[1, 2] + sg[5] * Wg[2, 2]
            # ρ = Σ M̃_k r_kk, h̃ = (I - nnᵀ) ρ / |a3|
            px = Mt0 * sf[6] + Mt1 * sf[12] + Mt2 * sf[9]
            py = Mt0 * sf[7] + Mt1 * sf[13] + Mt2 * sf[10]
            pz = Mt0 * sf[8] + Mt1 * sf[14] + Mt2 * sf[11]
            rn = px * n0 + py * n1 + pz * n2
            hx = (px - rn * n0) / na; hy = (py - rn * n1) / na; hz = (pz - rn * n2) / na
            w = dA[e, g]
            # the force is Σ_d S_d,t V_d: V_ξ, V_η from the membrane resultants and r_η × h̃,
            # h̃ × r_ξ (the normal's variation), V_kk = -M̃_k n
            v1x = w * (Nt0 * r1x + 0.5 * Nt2 * r2x - (r2y * hz - r2z * hy))
            v1y = w * (Nt0 * r1y + 0.5 * Nt2 * r2y - (r2z * hx - r2x * hz))
            v1z = w * (Nt0 * r1z + 0.5 * Nt2 * r2z - (r2x * hy - r2y * hx))
            v2x = w * (Nt1 * r2x + 0.5 * Nt2 * r1x - (hy * r1z - hz * r1y))
            v2y = w * (Nt1 * r2y + 0.5 * Nt2 * r1y - (hz * r1x - hx * r1z))
            v2z = w * (Nt1 * r2z + 0.5 * Nt2 * r1z - (hx * r1y - hy * r1x))
            m0 = -w * Mt0; m1 = -w * Mt1; m2 = -w * Mt2
            for t in range(12):
                s1 = tables[g, 1, t]
                s2 = tables[g, 2, t]
                sb = m0 * tables[g, 3, t] + m2 * tables[g, 4, t] + m1 * tables[g, 5, t]
                F[t, 0] += s1 * v1x + s2 * v2x + sb * n0
                F[t, 1] += s1 * v1y + s2 * v2y + sb * n1
                F[t, 2] += s1 * v1z + s2 * v2z + sb * n2
        for t in range(12):
            st = scale[e, t]
            for l in range(3):
                Fe[e, 3 * t + l] = st * F[t, l]


@njit(cache=True)
def internal_force_and_tangent(q, dofs, tables, scale, W, dA, stress, moduli, Fe, Ke, symmetric=True):
    """Forces Fe (ne, 36) and analytic tangents Ke (ne, 36, 36).

    K = Σ_gp [Bᵀ D6 B + G_m(N) + G_b(M)] dA with the section moduli D6 = [[A, B], [B, D]]
    (moduli (ne, ngp, 6, 6); for a layered section the consistent elasto-plastic
    moduli integrated through the thickness, Li et al. Eqs. 76-84) and both geometric
    terms: membrane G_m and the second derivative of the normal in G_b.
    symmetric=False for unsymmetric moduli (the approximate Gerstmayr return): the
    material part is then accumulated in full instead of as its upper triangle.
    """
    ne = dofs.shape[0]
    ngp = tables.shape[0]
    X, S, R, n, gb = _surface_work()
    rho = np.empty(3)
    h = np.empty(3)
    hi = np.empty((3, 3))
    c1 = np.empty(3)
    c2 = np.empty(3)
    B = np.empty((6, 36))
    DB = np.empty((6, 36))
    A = np.empty((12, 3, 3))     # ∂a3/∂X_t
    Nd = np.empty((12, 3, 3))    # ∂n/∂X_t
    HA = np.empty((12, 3, 3))    # Hg ∂a3/∂X_s
    Hg = np.empty((3, 3))
    P = np.empty((3, 3))
    st = np.empty(12)
    Km = np.zeros((36, 36))
    for e in range(ne):
        if not symmetric:
            Km[:, :] = 0.0
        _gather(q, dofs, e, X)
        for j in range(36):
            Fe[e, j] = 0.0
            for k in range(36):
                Ke[e, j, k] = 0.0
        for g in range(ngp):
            na = _surface_at(tables, scale, e, g, X, S, R, n, gb)
            w = dA[e, g]
            Nt0, Nt1, Nt2, Mt0, Mt1, Mt2 = _contravariant_resultants(stress, W, e, g)
            for a in range(3):
                for b in range(3):
                    P[a, b] = -n[a] * n[b]
                P[a, a] += 1.0
            _add_gp_force(S, R, n, na, Nt0, Nt1, Nt2, Mt0, Mt1, Mt2, w, Fe, e, rho, h, c1, c2, st)
            # --- strain-displacement matrix B (6, 36) ---
            # h_i = P ρ_i/|a3| with ρ_i = Σ_k W[i,k] r_kk
            for i in range(3):
                for l in range(3):
                    rho[l] = W[e, g, i, 0] * R[3, l] + W[e, g, i, 1] * R[5, l] + W[e, g, i, 2] * R[4, l]
                rn = rho[0] * n[0] + rho[1] * n[1] + rho[2] * n[2]
                for l in range(3):
                    hi[i, l] = (rho[l] - rn * n[l]) / na
            for i in range(3):
                w0 = W[e, g, i, 0]
                w1 = W[e, g, i, 1]
                w2 = W[e, g, i, 2]
                _cross(R[2], hi[i], c1)
                _cross(hi[i], R[1], c2)
                for t in range(12):
                    sx = S[1, t]
                    sy = S[2, t]
                    sb = w0 * S[3, t] + w1 * S[5, t] + w2 * S[4, t]
                    for l in range(3):
                        B[i, 3 * t + l] = w0 * sx * R[1, l] + w1 * sy * R[2, l] + 0.5 * w2 * (sx * R[2, l] + sy * R[1, l])
                        B[3 + i, 3 * t + l] = -(sb * n[l] + sx * c1[l] + sy * c2[l])
            for i in range(6):
                for j in range(36):
                    s = 0.0
                    for k in range(6):
                        s += moduli[e, g, i, k] * B[k, j]
                    DB[i, j] = s * w
            if symmetric:
                for j in range(36):
                    for k in range(j, 36):
                        s = 0.0
                        for i in range(6):
                            s += B[i, j] * DB[i, k]
                        Ke[e, j, k] += s
            else:
                for j in range(36):
                    for k in range(36):
                        s = 0.0
                        for i in range(6):
                            s += B[i, j] * DB[i, k]
                        Km[j, k] += s
            # --- geometric stiffness, membrane: (Σ Ñ_k ∂²ε^c_k) ⊗ I3 ---
            for t in range(12):
                for s_ in range(t, 12):
                    gm = w * (Nt0 * S[1, t] * S[1, s_] + Nt1 * S[2, t] * S[2, s_]
                              + 0.5 * Nt2 * (S[1, t] * S[2, s_] + S[2, t] * S[1, s_]))
                    for l in range(3):
                        Ke[e, 3 * t + l, 3 * s_ + l] += gm
            # --- geometric stiffness, bending: -Hessian of ρ(X)·n(X) ---
            # A_t = ∂a3/∂X_t = -S_tξ [r_η]× + S_tη [r_ξ]× ; N_t = P A_t/|a3|
            for t in range(12):
                sx = S[1, t]
                sy = S[2, t]
                # [v]× = [[0,-v2,v1],[v2,0,-v0],[-v1,v0,0]]
                vx0 = -sx * R[2, 0] + sy * R[1, 0]
                vx1 = -sx * R[2, 1] + sy * R[1, 1]
                vx2 = -sx * R[2, 2] + sy * R[1, 2]
                A[t, 0, 0] = 0.0
                A[t, 0, 1] = -vx2
                A[t, 0, 2] = vx1
                A[t, 1, 0] = vx2
                A[t, 1, 1] = 0.0
                A[t, 1, 2] = -vx0
                A[t, 2, 0] = -vx1
                A[t, 2, 1] = vx0
                A[t, 2, 2] = 0.0
                for a in range(3):
                    for b in range(3):
                        Nd[t, a, b] = (P[a, 0] * A[t, 0, b] + P[a, 1] * A[t, 1, b] + P[a, 2] * A[t, 2, b]) / na
            # h̃ is still in h; ρ is overwritten by the B loop above: rebuild it
            for l in range(3):
                rho[l] = Mt0 * R[3, l] + Mt1 * R[5, l] + Mt2 * R[4, l]
            rn = rho[0] * n[0] + rho[1] * n[1] + rho[2] * n[2]
            inv2 = 1.0 / (na * na)
            for a in range(3):
                for b in range(3):
                    Hg[a, b] = -inv2 * (rho[a] * n[b] + n[a] * rho[b] - 3.0 * rn * n[a] * n[b])
                Hg[a, a] -= inv2 * rn
            for s_ in range(12):
                for a in range(3):
                    for b in range(3):
                        HA[s_, a, b] = Hg[a, 0] * A[s_, 0, b] + Hg[a, 1] * A[s_, 1, b] + Hg[a, 2] * A[s_, 2, b]
            for t in range(12):
                for s_ in range(t, 12):
                    cts = S[1, t] * S[2, s_] - S[2, t] * S[1, s_]
                    for a in range(3):
                        for b in range(3):
                            v = st[t] * Nd[s_, a, b] + st[s_] * Nd[t, b, a]
                            v += A[t, 0, a] * HA[s_, 0, b] + A[t, 1, a] * HA[s_, 1, b] + A[t, 2, a] * HA[s_, 2, b]
                            Ke[e, 3 * t + a, 3 * s_ + b] -= w * v
                    # -c_ts [h]× contributes -(-c_ts [h]×) = +c_ts [h]×
                    Ke[e, 3 * t + 0, 3 * s_ + 1] += w * cts * (-h[2])
                    Ke[e, 3 * t + 0, 3 * s_ + 2] += w * cts * h[1]
                    Ke[e, 3 * t + 1, 3 * s_ + 0] += w * cts * h[2]
                    Ke[e, 3 * t + 1, 3 * s_ + 2] += w * cts * (-h[0])
                    Ke[e, 3 * t + 2, 3 * s_ + 0] += w * cts * (-h[1])
                    Ke[e, 3 * t + 2, 3 * s_ + 1] += w * cts * h[0]
        # mirror the upper triangle (diagonal 3x3 blocks of the geometric terms are
        # symmetric Hessian blocks, so their lower entries equal the upper ones)
        for j in range(36):
            for k in range(j + 1, 36):
                Ke[e, k, j] = Ke[e, j, k]
        if not symmetric:
            for j in range(36):
                for k in range(36):
                    Ke[e, j, k] += Km[j, k]
    return


@njit(cache=True)
def elastic_section(eps, moduli, stress):
    """Linear resultants: stress = moduli @ eps per (element, gp) (Li et al. Eq. 40)."""
    ne, ngp = eps.shape[0], eps.shape[1]
    for e in range(ne):
        for g in range(ngp):
            for i in range(6):
                s = 0.0
                for k in range(6):
                    s += moduli[e, g, i, k] * eps[e, g, k]
                stress[e, g, i] = s
