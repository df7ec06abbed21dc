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
from ..arrays import FloatArray

__all__ = ["EXACT", "GERSTMAYR", "HISTORY_SIZE", "SIXTH", "THIRD", "layered_plastic_work", "layered_section",
           "layered_stored_energy", "return_map_exact", "return_map_gerstmayr"]

HISTORY_SIZE = 7
EXACT, GERSTMAYR = 0, 1
SIXTH, THIRD = 1.0 / 6.0, 1.0 / 3.0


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


@njit(cache=True, inline="always")
def _fill_symmetric(C, c00, c11, c01, c02, c12, c22):
    C[0, 0] = c00
    C[1, 1] = c11
    C[0, 1] = C[1, 0] = c01
    C[0, 2] = C[2, 0] = c02
    C[1, 2] = C[2, 1] = c12
    C[2, 2] = c22


@njit(cache=True, inline="always")
def _exact_plastic(st0, st1, st2, ep_n, E, nu, sy0, K):
    """Allocation-free closed-form return from a trial stress outside the yield surface
    (the plastic branch of return_map_exact, same equations).  Returns the stress,
    Δγ, the consistent tangent's 6 independent entries (C11, C22, C12, C13, C23, C33)."""
    A1 = (st0 + st1) ** 2
    A2 = (st1 - st0) ** 2
    A3 = st2 * st2
    G = 0.5 * E / (1.0 + nu)
    c1 = E / (3.0 * (1.0 - nu))
    sy = sy0 + K * ep_n
    # Newton on φ(Δγ) = √(3ξ/2) - σ_y(ε̄ᵖ_n + Δγ √(2ξ/3)), the yield condition in terms of
    # the equivalent stress: far less curved in Δγ than ½ξ - ⅓σ_y² (Box 9.5), so it
    # needs 2-3 iterations instead of 6-15.  Start: the exact root when E/(3(1-ν)) = 2G,
    # with the two eigen-scalings replaced by their ξ-weighted mean c̄.
    xi_t = A1 / 6.0 + 0.5 * A2 + 2.0 * A3
    q_t = np.sqrt(1.5 * xi_t)
    cbar = (A1 / 6.0 * c1 + (0.5 * A2 + 2.0 * A3) * 2.0 * G) / xi_t
    dg = (q_t - sy) / (sy * cbar + 2.0 / 3.0 * K * q_t)
    lo, hi = 0.0, -1.0                    # bracket: φ decreases in Δγ, φ(0) > 0
    for it in range(60):
        b1 = 1.0 + c1 * dg
        b2 = 1.0 + 2.0 * G * dg
        xi = A1 / (6.0 * b1 * b1) + (0.5 * A2 + 2.0 * A3) / (b2 * b2)
        qe = np.sqrt(1.5 * xi)
        r = np.sqrt(2.0 * xi / 3.0)
        phi = qe - (sy + K * dg * r)
        if phi > 0.0:
            lo = dg
        else:
            hi = dg
        if abs(phi) <= 1e-13 * sy:
            break
        dxi = -A1 * c1 / (3.0 * b1 * b1 * b1) - 2.0 * G * (A2 + 4.0 * A3) / (b2 * b2 * b2)
        dphi = 0.75 * dxi / qe - K * (r + dg * dxi / (3.0 * r))
        new = dg - phi / dphi
        if hi < 0.0:
            if not (new > lo) or not np.isfinite(new):
                new = 2.0 * lo + 1e-12 / G
        elif not (lo < new < hi):
            new = 0.5 * (lo + hi)
        if abs(new - dg) <= 1e-15 * abs(new):
            dg = new
            break
        dg = new
    a1 = 1.0 / (1.0 + c1 * dg)
    a2 = 1.0 / (1.0 + 2.0 * G * dg)
    s0 = 0.5 * (a1 + a2) * st0 + 0.5 * (a1 - a2) * st1
    s1 = 0.5 * (a1 - a2) * st0 + 0.5 * (a1 + a2) * st1
    s2 = a2 * st2
    p0 = (2.0 * s0 - s1) / 3.0
    p1 = (2.0 * s1 - s0) / 3.0
    p2 = 2.0 * s2
    xi = s0 * p0 + s1 * p1 + s2 * p2
    e1 = 3.0 * E / (3.0 * (1.0 - nu) + E * dg)
    e2 = 2.0 * G / (1.0 + 2.0 * G * dg)
    e3 = G / (1.0 + 2.0 * G * dg)
    X00 = 0.5 * (e1 + e2)
    X01 = 0.5 * (e1 - e2)
    n0 = X00 * p0 + X01 * p1
    n1 = X01 * p0 + X00 * p1
    n2 = e3 * p2
    alpha = 1.0 / (p0 * n0 + p1 * n1 + p2 * n2 + 2.0 * xi * K / (3.0 - 2.0 * K * dg))
    return (s0, s1, s2, dg, p0, p1, p2, xi,
            X00 - alpha * n0 * n0, X00 - alpha * n1 * n1, X01 - alpha * n0 * n1,
            -alpha * n0 * n2, -alpha * n1 * n2, e3 - alpha * n2 * n2)


@njit(cache=True)
def return_map_exact(eps: FloatArray, hist_n: FloatArray, E: float, nu: float, sy0: float, K: float,
                     sig: FloatArray, Cep: FloatArray, hist: FloatArray) -> float:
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
    (s0, s1, s2, dg, p0, p1, p2, xi, c00, c11, c01, c02, c12, c22) = _exact_plastic(st0, st1, st2, ep_n, E, nu,
                                                                                   sy0, K)
    sig[0] = s0
    sig[1] = s1
    sig[2] = s2
    hist[0] = hist_n[0] + dg * p0
    hist[1] = hist_n[1] + dg * p1
    hist[2] = hist_n[2] + dg * p2
    hist[3] = ep_n + dg * np.sqrt(2.0 * xi / 3.0)
    hist[4] = s0
    hist[5] = s1
    hist[6] = s2
    _fill_symmetric(Cep, c00, c11, c01, c02, c12, c22)
    return dg


@njit(cache=True, inline="always")
def _P_dot(a, b):
    """aᵀ P b."""
    return ((2.0 * a[0] - a[1]) * b[0] + (2.0 * a[1] - a[0]) * b[1]) / 3.0 + 2.0 * a[2] * b[2]


@njit(cache=True)
def _frozen_direction_root(st, d, C, R2):
    """Smallest root Δγ of |σt - Δγ C P d|²_P = R², or -1 when there is none."""
    Pd = np.empty(3)
    _P_times(d, Pd)
    m = np.empty(3)
    _matvec(C, Pd, m)
    a = _P_dot(m, m)
    b = -2.0 * _P_dot(st, m)
    c = _P_dot(st, st) - R2
    disc = b * b - 4.0 * a * c
    if disc < 0.0 or a <= 0.0:
        return -1.0
    return (-b - np.sqrt(disc)) / (2.0 * a)


@njit(cache=True)
def return_map_gerstmayr(eps: FloatArray, hist_n: FloatArray, E: float, nu: float, sy0: float, K: float,
                         sig: FloatArray, Cep: FloatArray, hist: FloatArray) -> float:
    """Approximate return (Gerstmayr 2004; Li et al. Eqs. 72-75), see module doc.

    Flow direction d = σ_n (the converged stress) and yield radius R(ε̄ᵖ_n) frozen:
    σ = σt - Δγ C P d on |σ|_P = R, a quadratic in Δγ.  Where σ_n carries no direction
    (first yield from near zero) or the frozen direction never reaches the yield surface
    (no real root), d = σt is used; should that fail too, the exact return is taken.
    Tangent: dΔγ/dε = σᵀP A /(σᵀP m), C_ep = A - m ⊗ dΔγ/dε with m = C P d and
    A = ∂σ/∂ε|Δγ (C for a frozen d, C - Δγ C P C for d = σt)."""
    C = np.empty((3, 3))
    _elastic_matrix(E, nu, C)
    ee = np.empty(3)
    for k in range(3):
        ee[k] = eps[k] - hist_n[k]
    st = np.empty(3)
    _matvec(C, ee, st)
    ep_n = hist_n[3]
    R2 = 2.0 / 3.0 * (sy0 + K * ep_n) ** 2
    ft = _P_dot(st, st) - R2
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
    d = np.empty(3)
    for k in range(3):
        d[k] = hist_n[4 + k]
    trial_direction = _P_dot(d, d) < 1e-6 * R2
    dg = -1.0 if trial_direction else _frozen_direction_root(st, d, C, R2)
    if dg < 0.0:
        trial_direction = True
        for k in range(3):
            d[k] = st[k]
        dg = _frozen_direction_root(st, d, C, R2)
        if dg < 0.0:
            return return_map_exact(eps, hist_n, E, nu, sy0, K, sig, Cep, hist)
    Pd = np.empty(3)
    _P_times(d, Pd)
    m = np.empty(3)
    _matvec(C, Pd, m)
    for k in range(3):
        sig[k] = st[k] - dg * m[k]
        hist[k] = hist_n[k] + dg * Pd[k]
        hist[4 + k] = sig[k]
    hist[3] = ep_n + dg * np.sqrt(2.0 / 3.0 * _P_dot(d, d))
    A = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            A[i, j] = C[i, j]
    if trial_direction:
        # m = C P σt(ε): ∂σ/∂ε = C - Δγ C P C
        PC = np.empty(3)
        for j in range(3):
            PC[0] = (2.0 * C[0, j] - C[1, j]) / 3.0      # column j of P C
            PC[1] = (2.0 * C[1, j] - C[0, j]) / 3.0
            PC[2] = 2.0 * C[2, j]
            for i in range(3):
                A[i, j] -= dg * (C[i, 0] * PC[0] + C[i, 1] * PC[1] + C[i, 2] * PC[2])
    Ps = np.empty(3)
    _P_times(sig, Ps)
    den = Ps[0] * m[0] + Ps[1] * m[1] + Ps[2] * m[2]
    for j in range(3):
        g = (Ps[0] * A[0, j] + Ps[1] * A[1, j] + Ps[2] * A[2, j]) / den
        for i in range(3):
            Cep[i, j] = A[i, j] - m[i] * g
    return dg


@njit(cache=True)
def layered_section(eps: FloatArray, hist_n: FloatArray, z: FloatArray, wz: FloatArray, E: float, nu: float,
                    sy0: float, K: float, method: int, stress: FloatArray, moduli: FloatArray, hist: FloatArray,
                    want_moduli: bool = True) -> None:
    """Through-thickness integration per (element, gp) at the resultant level.

    eps (ne, ngp, 6) = (ε_m, χ); layer k at height z[k] with weight wz[k] (Gauss-Legendre
    on [-h/2, h/2]) has ε = ε_m + z χ.  Writes stress (ne, ngp, 6) = (N, M), the trial
    history hist (ne, ngp, nl, 7) from the committed hist_n, and if want_moduli the
    section moduli (ne, ngp, 6, 6) = [[A, B], [B, D]], A = Σ w C_ep, B = Σ w z C_ep,
    D = Σ w z² C_ep.  Elastic layers only add their weights (C times Σw, Σwz, Σwz²), so
    a mostly elastic section costs little more than the resultant path; the exact
    return is allocation-free (_exact_plastic).
    """
    ne, ngp = eps.shape[0], eps.shape[1]
    nl = z.shape[0]
    f = E / (1.0 - nu * nu)
    C00 = f
    C01 = f * nu
    C22 = f * 0.5 * (1.0 - nu)
    e = np.empty(3)
    sv = np.empty(3)
    Cep = np.empty((3, 3))
    for el in range(ne):
        for g in range(ngp):
            # scalars and 4-index access, no per-layer array views: this loop runs at every
            # layer point of every residual (3.3x faster than with views, issue "fast stepping")
            em0, em1, em2 = eps[el, g, 0], eps[el, g, 1], eps[el, g, 2]
            ch0, ch1, ch2 = eps[el, g, 3], eps[el, g, 4], eps[el, g, 5]
            N0 = N1 = N2 = M0 = M1 = M2 = 0.0
            w0 = w1 = w2 = 0.0             # Σw, Σwz, Σwz² of the elastic layers
            if want_moduli:
                for i in range(6):
                    for j in range(6):
                        moduli[el, g, i, j] = 0.0
            for k in range(nl):
                zk = z[k]
                ee0 = em0 + zk * ch0 - hist_n[el, g, k, 0]
                ee1 = em1 + zk * ch1 - hist_n[el, g, k, 1]
                ee2 = em2 + zk * ch2 - hist_n[el, g, k, 2]
                st0 = C00 * ee0 + C01 * ee1
                st1 = C01 * ee0 + C00 * ee1
                st2 = C22 * ee2
                ep_n = hist_n[el, g, k, 3]
                sy = sy0 + K * ep_n
                xi_t = (st0 + st1) ** 2 * SIXTH + 0.5 * (st1 - st0) ** 2 + 2.0 * st2 * st2
                w = wz[k]
                wzk = w * zk
                elastic = 0.5 * xi_t - sy * sy * THIRD <= 1e-10 * sy * sy
                if elastic:
                    s0, s1, s2 = st0, st1, st2
                    for i in range(4):
                        hist[el, g, k, i] = hist_n[el, g, k, i]
                    w0 += w
                    w1 += wzk
                    w2 += wzk * zk
                elif method == EXACT:
                    (s0, s1, s2, dg, p0, p1, p2, xi, c00, c11, c01, c02, c12, c22) = _exact_plastic(
                        st0, st1, st2, ep_n, E, nu, sy0, K)
                    hist[el, g, k, 0] = hist_n[el, g, k, 0] + dg * p0
                    hist[el, g, k, 1] = hist_n[el, g, k, 1] + dg * p1
                    hist[el, g, k, 2] = hist_n[el, g, k, 2] + dg * p2
                    hist[el, g, k, 3] = ep_n + dg * np.sqrt(2.0 * xi / 3.0)
                    if want_moduli:
                        _fill_symmetric(Cep, c00, c11, c01, c02, c12, c22)
                else:
                    e[0] = em0 + zk * ch0
                    e[1] = em1 + zk * ch1
                    e[2] = em2 + zk * ch2
                    return_map_gerstmayr(e, hist_n[el, g, k], E, nu, sy0, K, sv, Cep, hist[el, g, k])
                    s0, s1, s2 = sv[0], sv[1], sv[2]
                hist[el, g, k, 4] = s0
                hist[el, g, k, 5] = s1
                hist[el, g, k, 6] = s2
                N0 += w * s0
                N1 += w * s1
                N2 += w * s2
                M0 += wzk * s0
                M1 += wzk * s1
                M2 += wzk * s2
                if want_moduli and not elastic:
                    wzz = wzk * zk
                    for i in range(3):
                        for j in range(3):
                            c = Cep[i, j]
                            moduli[el, g, i, j] += w * c
                            moduli[el, g, i, 3 + j] += wzk * c
                            moduli[el, g, 3 + i, j] += wzk * c
                            moduli[el, g, 3 + i, 3 + j] += wzz * c
            stress[el, g, 0] = N0
            stress[el, g, 1] = N1
            stress[el, g, 2] = N2
            stress[el, g, 3] = M0
            stress[el, g, 4] = M1
            stress[el, g, 5] = M2
            if want_moduli:
                for (i, j, c) in ((0, 0, C00), (0, 1, C01), (1, 0, C01), (1, 1, C00), (2, 2, C22)):
                    moduli[el, g, i, j] += w0 * c
                    moduli[el, g, i, 3 + j] += w1 * c
                    moduli[el, g, 3 + i, j] += w1 * c
                    moduli[el, g, 3 + i, 3 + j] += w2 * c


@njit(cache=True)
def layered_stored_energy(eps: FloatArray, hist: FloatArray, z: FloatArray, wz: FloatArray, dA: FloatArray,
                          E: float, nu: float) -> float:
    """Σ dA Σ_k w_k ½ (ε - εᵖ)ᵀ C (ε - εᵖ): the stored elastic energy of layered sections."""
    C = np.empty((3, 3))
    _elastic_matrix(E, nu, C)
    ne, ngp = eps.shape[0], eps.shape[1]
    total = 0.0
    ee = np.empty(3)
    for el in range(ne):
        for g in range(ngp):
            s = 0.0
            for k in range(z.shape[0]):
                for i in range(3):
                    ee[i] = eps[el, g, i] + z[k] * eps[el, g, 3 + i] - hist[el, g, k, i]
                u = 0.0
                for i in range(3):
                    for j in range(3):
                        u += ee[i] * C[i, j] * ee[j]
                s += 0.5 * wz[k] * u
            total += dA[el, g] * s
    return total


@njit(cache=True)
def layered_plastic_work(hist_n: FloatArray, hist: FloatArray, wz: FloatArray, dA: FloatArray) -> float:
    """Σ dA Σ_k w_k ½(σ_n + σ)·(εᵖ - εᵖ_n) from the committed history hist_n to the
    trial one hist (sections.LayeredSection.plastic_work_increment; a kernel: it runs
    at every converged step)."""
    ne, ngp, nl = hist.shape[0], hist.shape[1], hist.shape[2]
    total = 0.0
    for el in range(ne):
        for g in range(ngp):
            s = 0.0
            for k in range(nl):
                if hist[el, g, k, 3] != hist_n[el, g, k, 3]:          # elastic layers dissipate nothing
                    d = 0.0
                    for i in range(3):
                        d += (hist_n[el, g, k, 4 + i] + hist[el, g, k, 4 + i]) * (hist[el, g, k, i] - hist_n[el, g, k, i])
                    s += wz[k] * d
            total += dA[el, g] * s
    return 0.5 * total
