"""Plane-stress von Mises plasticity with linear isotropic hardening (Li et al. §3.2-3.5).

Voigt notation σ = [σ11, σ22, σ12], ε = [ε11, ε22, 2ε12]; P = (1/3)[[2,-1,0],[-1,2,0],
[0,0,6]] (Eq. 32); yield Φ = ½ σᵀPσ - ⅓ σ_y², σ_y = σY + K ε̄ᵖ; flow ε̇ᵖ = γ̇ Pσ.

`return_map_exact`: Simo-Taylor closed form in the common eigenbasis of P and C
(Eqs. 59-71; de Souza Neto et al. Boxes 9.4-9.5): the trial stress is scaled per
eigen-component by 1/b1, 1/b2 and the scalar consistency equation in Δγ is solved by a
safeguarded Newton iteration (bisection whenever a Newton step leaves the bracket, so
it cannot diverge); consistent tangent C_ep = Ξ - α n nᵀ (Eqs. 76-84, Box 9.6).

`return_map_gerstmayr`: the approximate method the paper compares with (Eqs. 72-75):
flow direction frozen at the stress of the last converged state (the trial stress on
first yield), yield radius frozen at t_n, so Δγ solves a quadratic; its tangent is the
exact derivative of that approximate map (unsymmetric in general).

History per layer point (7): ε^p (3), ε̄ᵖ, σ at the last converged state (3).
"""
import numpy as np
from numba import njit

HISTORY_SIZE = 7
EXACT, GERSTMAYR = 0, 1


@njit(cache=True, inline="always")
def _elastic_matrix(E, nu, C):
    f = E / (1.0 - nu * nu)
    C[0, 0] = f
    C[0, 1] = f * nu
    C[0, 2] = 0.0
    C[1, 0] = f * nu
    C[1, 1] = f
    C[1, 2] = 0.0
    C[2, 0] = 0.0
    C[2, 1] = 0.0
    C[2, 2] = f * 0.5 * (1.0 - nu)


@njit(cache=True, inline="always")
def _P_times(s, out):
    out[0] = (2.0 * s[0] - s[1]) / 3.0
    out[1] = (2.0 * s[1] - s[0]) / 3.0
    out[2] = 2.0 * s[2]


@njit(cache=True, inline="always")
def _matvec(A, x, out):
    for i in range(3):
        out[i] = A[i, 0] * x[0] + A[i, 1] * x[1] + A[i, 2] * x[2]


@njit(cache=True)
def return_map_exact(eps, hist_n, E, nu, sy0, K, sig, Cep, hist):
    """One layer point. Writes sig (3), Cep (3,3), hist (7); returns Δγ (0 if elastic)."""
    C = np.empty((3, 3))
    _elastic_matrix(E, nu, C)
    ee0 = eps[0] - hist_n[0]
    ee1 = eps[1] - hist_n[1]
    ee2 = eps[2] - hist_n[2]
    st0 = C[0, 0] * ee0 + C[0, 1] * ee1
    st1 = C[1, 0] * ee0 + C[1, 1] * ee1
    st2 = C[2, 2] * ee2
    ep_n = hist_n[3]
    A1 = (st0 + st1) ** 2
    A2 = (st1 - st0) ** 2
    A3 = st2 * st2
    xi_t = A1 / 6.0 + 0.5 * A2 + 2.0 * A3
    sy = sy0 + K * ep_n
    phi_t = 0.5 * xi_t - sy * sy / 3.0
    for k in range(3):
        hist[k] = hist_n[k]
    hist[3] = ep_n
    if phi_t <= 1e-10 * sy * sy:
        sig[0] = st0
        sig[1] = st1
        sig[2] = st2
        for i in range(3):
            for j in range(3):
                Cep[i, j] = C[i, j]
        hist[4] = st0
        hist[5] = st1
        hist[6] = st2
        return 0.0
    G = 0.5 * E / (1.0 + nu)
    c1 = E / (3.0 * (1.0 - nu))
    # Newton on Φ̃(Δγ) = ½ξ(Δγ) - ⅓σ_y²(ε̄ᵖ(Δγ)), decreasing in Δγ; bracket [lo, hi]
    lo, hi = 0.0, -1.0
    dg = 0.0
    scale = sy * sy
    for it in range(100):
        b1 = 1.0 + c1 * dg
        b2 = 1.0 + 2.0 * G * dg
        xi = A1 / (6.0 * b1 * b1) + (0.5 * A2 + 2.0 * A3) / (b2 * b2)
        sxi = np.sqrt(xi)
        ep = ep_n + dg * np.sqrt(2.0 * xi / 3.0)
        syk = sy0 + K * ep
        phi = 0.5 * xi - syk * syk / 3.0
        if phi > 0.0:
            lo = dg
        else:
            hi = dg
        if abs(phi) <= 1e-13 * scale:
            break
        dxi = -A1 * c1 / (3.0 * b1 ** 3) - 2.0 * G * (A2 + 4.0 * A3) / (b2 ** 3)
        Hbar = 2.0 * syk * K * np.sqrt(2.0 / 3.0) * (sxi + dg * dxi / (2.0 * sxi))
        dphi = 0.5 * dxi - Hbar / 3.0
        new = dg - phi / dphi
        if hi < 0.0:
            # no upper bound yet: Newton from the convex side overshoots at most to the
            # root's right; guard against a non-positive or non-finite step
            if not (new > lo) or not np.isfinite(new):
                new = 2.0 * lo + 1e-12 / G
        elif not (lo < new < hi):
            new = 0.5 * (lo + hi)
        if abs(new - dg) <= 1e-15 * abs(new):
            dg = new
            break
        dg = new
    b1 = 1.0 + c1 * dg
    b2 = 1.0 + 2.0 * G * dg
    a1 = 1.0 / b1
    a2 = 1.0 / b2
    sig[0] = 0.5 * (a1 + a2) * st0 + 0.5 * (a1 - a2) * st1
    sig[1] = 0.5 * (a1 - a2) * st0 + 0.5 * (a1 + a2) * st1
    sig[2] = a2 * st2
    Ps = np.empty(3)
    _P_times(sig, Ps)
    xi = sig[0] * Ps[0] + sig[1] * Ps[1] + sig[2] * Ps[2]
    for k in range(3):
        hist[k] = hist_n[k] + dg * Ps[k]
    hist[3] = ep_n + dg * np.sqrt(2.0 * xi / 3.0)
    hist[4] = sig[0]
    hist[5] = sig[1]
    hist[6] = sig[2]
    # consistent tangent (Eqs. 76-84): Ξ = [C⁻¹ + Δγ P]⁻¹, n = ΞPσ
    e1 = 3.0 * E / (3.0 * (1.0 - nu) + E * dg)
    e2 = 2.0 * G / (1.0 + 2.0 * G * dg)
    e3 = G / (1.0 + 2.0 * G * dg)
    X00 = 0.5 * (e1 + e2)
    X01 = 0.5 * (e1 - e2)
    n0 = X00 * Ps[0] + X01 * Ps[1]
    n1 = X01 * Ps[0] + X00 * Ps[1]
    n2 = e3 * Ps[2]
    alpha = 1.0 / (Ps[0] * n0 + Ps[1] * n1 + Ps[2] * n2 + 2.0 * xi * K / (3.0 - 2.0 * K * dg))
    nn = (n0, n1, n2)
    for i in range(3):
        for j in range(3):
            Cep[i, j] = -alpha * nn[i] * nn[j]
    Cep[0, 0] += X00
    Cep[1, 1] += X00
    Cep[0, 1] += X01
    Cep[1, 0] += X01
    Cep[2, 2] += e3
    return dg


@njit(cache=True)
def return_map_gerstmayr(eps, hist_n, E, nu, sy0, K, sig, Cep, hist):
    """Approximate return (Gerstmayr 2004; Li et al. Eqs. 72-75), see module doc."""
    C = np.empty((3, 3))
    _elastic_matrix(E, nu, C)
    ee = np.empty(3)
    for k in range(3):
        ee[k] = eps[k] - hist_n[k]
    st = np.empty(3)
    _matvec(C, ee, st)
    Pst = np.empty(3)
    _P_times(st, Pst)
    ep_n = hist_n[3]
    R2 = 2.0 / 3.0 * (sy0 + K * ep_n) ** 2
    ft = st[0] * Pst[0] + st[1] * Pst[1] + st[2] * Pst[2] - R2
    for k in range(4):
        hist[k] = hist_n[k]
    if ft <= 1e-10 * R2:
        for k in range(3):
            sig[k] = st[k]
            hist[4 + k] = st[k]
        for i in range(3):
            for j in range(3):
                Cep[i, j] = C[i, j]
        return 0.0
    sn = np.empty(3)
    for k in range(3):
        sn[k] = hist_n[4 + k]
    Psn = np.empty(3)
    _P_times(sn, Psn)
    if sn[0] * Psn[0] + sn[1] * Psn[1] + sn[2] * Psn[2] < 1e-6 * R2:
        # first yield from (near) zero stress: no flow direction at t_n, use the trial stress
        for k in range(3):
            sn[k] = st[k]
        _P_times(sn, Psn)
    m = np.empty(3)
    _matvec(C, Psn, m)                           # C P σ_n
    Pm = np.empty(3)
    _P_times(m, Pm)
    a = m[0] * Pm[0] + m[1] * Pm[1] + m[2] * Pm[2]
    b = -2.0 * (st[0] * Pm[0] + st[1] * Pm[1] + st[2] * Pm[2])
    c = ft
    disc = b * b - 4.0 * a * c
    if disc < 0.0:
        # the frozen direction cannot reach the yield surface: closest approach
        dg = -b / (2.0 * a)
    else:
        dg = (-b - np.sqrt(disc)) / (2.0 * a)       # smallest positive root (c > 0, b < 0)
    for k in range(3):
        sig[k] = st[k] - dg * m[k]
        hist[k] = hist_n[k] + dg * Psn[k]
        hist[4 + k] = sig[k]
    hist[3] = ep_n + dg * np.sqrt(2.0 / 3.0 * (sn[0] * Psn[0] + sn[1] * Psn[1] + sn[2] * Psn[2]))
    # tangent of the approximate map: dΔγ/dε = -2 σᵀ P C /(2aΔγ + b)
    Ps = np.empty(3)
    _P_times(sig, Ps)
    den = 2.0 * a * dg + b
    g = np.empty(3)
    for j in range(3):
        g[j] = -2.0 * (C[0, j] * Ps[0] + C[1, j] * Ps[1] + C[2, j] * Ps[2]) / den
    for i in range(3):
        for j in range(3):
            Cep[i, j] = C[i, j] - m[i] * g[j]
    return dg


@njit(cache=True)
def layered_section(eps, hist_n, z, wz, E, nu, sy0, K, method, stress, moduli, hist):
    """Through-thickness integration per (element, gp) at the resultant level.

    eps (ne, ngp, 6) = (ε_m, χ); layer k at height z[k] with weight wz[k] (Gauss-Legendre
    on [-h/2, h/2]) has ε = ε_m + z χ.  Writes stress (ne, ngp, 6) = (N, M) and moduli
    (ne, ngp, 6, 6) = [[A, B], [B, D]] with A = Σ w C_ep, B = Σ w z C_ep, D = Σ w z² C_ep,
    and the trial history hist (ne, ngp, nl, 7) from the committed hist_n.
    """
    ne, ngp = eps.shape[0], eps.shape[1]
    nl = z.shape[0]
    e = np.empty(3)
    s = np.empty(3)
    Cep = np.empty((3, 3))
    for el in range(ne):
        for g in range(ngp):
            for i in range(6):
                stress[el, g, i] = 0.0
                for j in range(6):
                    moduli[el, g, i, j] = 0.0
            for k in range(nl):
                zk = z[k]
                for i in range(3):
                    e[i] = eps[el, g, i] + zk * eps[el, g, 3 + i]
                if method == EXACT:
                    return_map_exact(e, hist_n[el, g, k], E, nu, sy0, K, s, Cep, hist[el, g, k])
                else:
                    return_map_gerstmayr(e, hist_n[el, g, k], E, nu, sy0, K, s, Cep, hist[el, g, k])
                w = wz[k]
                wzk = w * zk
                wzz = wzk * zk
                for i in range(3):
                    stress[el, g, i] += w * s[i]
                    stress[el, g, 3 + i] += wzk * s[i]
                    for j in range(3):
                        c = Cep[i, j]
                        moduli[el, g, i, j] += w * c
                        moduli[el, g, i, 3 + j] += wzk * c
                        moduli[el, g, 3 + i, j] += wzk * c
                        moduli[el, g, 3 + i, 3 + j] += wzz * c
