"""Rigid bodies in natural coordinates (García de Jalón): q_b = [r, e1, e2, e3], the centre of
mass and the three body axes (12 coordinates), tied by six quadratic equations

    Φ_b = [½(e1·e1 - 1), ½(e2·e2 - 1), ½(e3·e3 - 1), e1·e2, e2·e3, e3·e1] = 0.

A material point at body coordinates x sits at r + Σ x_k e_k, so the kinetic energy is
½ m ṙ·ṙ + ½ Σ_ij J_ij ė_i·ė_j with J = ∫ρ x xᵀ = ½ tr(I) 1 - I (I the inertia tensor about
the centre in body axes): a constant mass matrix, as the ANCF shells have.  A moment M
(global axes) does the virtual work M·δθ with δθ = ½ Σ e_k × δe_k, so its generalised
force on e_k is ½ M × e_k; the angular velocity is ω = ½ Σ e_k × ė_k.  Arrays run over
all bodies at once (shapes (nb, ...)); no PETSc here.

The functions evaluated at every Newton iteration (Φ, Φ_q, the moments' forces) and at
every step (ω, L) are Numba kernels: on the one or two bodies of a scene, numpy's
per-call overhead was ~0.1 ms a call, a sixth of a §5.5 residual (issue "fast stepping").
"""
import numpy as np
from numba import njit

from ..arrays import Array, BoolArray, FloatArray, IntArray

__all__ = ["EQUATIONS_PER_BODY", "PAIRS", "add_constraint_force", "angular_momentum", "angular_velocity",
           "hessian", "jacobian", "mass_matrix", "moment_force", "residual", "skew", "velocity_term"]

EQUATIONS_PER_BODY = 6
PAIRS = ((0, 0), (1, 1), (2, 2), (0, 1), (1, 2), (2, 0))
_PAIR_I = np.array([i for i, _ in PAIRS])
_PAIR_J = np.array([j for _, j in PAIRS])


def mass_matrix(mass: float, inertia: Array) -> FloatArray:
    """(12, 12) constant mass matrix of one body."""
    inertia = np.asarray(inertia, float)
    J = 0.5 * np.trace(inertia) * np.eye(3) - inertia
    M = np.zeros((12, 12))
    M[:3, :3] = mass * np.eye(3)
    M[3:, 3:] = np.kron(J, np.eye(3))
    return M


@njit(cache=True)
def _pair_products(q, normality_factor, normality_shift, orthogonality_factor):
    """(nb, 6): for each pair (i, j) of PAIRS, f·(e_i·e_j) - shift on the diagonal pairs."""
    nb = q.shape[0]
    out = np.empty((nb, EQUATIONS_PER_BODY))
    for b in range(nb):
        for k in range(EQUATIONS_PER_BODY):
            i, j = _PAIR_I[k], _PAIR_J[k]
            d = 0.0
            for c in range(3):
                d += q[b, 3 + 3 * i + c] * q[b, 3 + 3 * j + c]
            if i == j:
                out[b, k] = normality_factor * d - normality_shift
            else:
                out[b, k] = orthogonality_factor * d
    return out


def residual(q: FloatArray) -> FloatArray:
    """Φ (nb, 6)."""
    return _pair_products(np.ascontiguousarray(q, dtype=float), 0.5, 0.5, 1.0)


@njit(cache=True)
def jacobian(q: FloatArray) -> FloatArray:
    """∂Φ/∂(e1, e2, e3): (nb, 6, 9) (the r columns are zero)."""
    nb = q.shape[0]
    G = np.zeros((nb, EQUATIONS_PER_BODY, 9))
    for b in range(nb):
        for k in range(EQUATIONS_PER_BODY):
            i, j = _PAIR_I[k], _PAIR_J[k]
            for c in range(3):
                if i == j:
                    G[b, k, 3 * i + c] = q[b, 3 + 3 * i + c]
                else:
                    G[b, k, 3 * i + c] = q[b, 3 + 3 * j + c]
                    G[b, k, 3 * j + c] = q[b, 3 + 3 * i + c]
    return G


def velocity_term(v: FloatArray) -> FloatArray:
    """Φ̈ - Φ_q q̈ = (Φ_q q̇)_q q̇ (nb, 6): ė_k·ė_k for the normality, 2 ė_i·ė_j for the
    orthogonality equations (the acceleration-level right-hand side is its negative)."""
    return _pair_products(np.ascontiguousarray(v, dtype=float), 1.0, 0.0, 2.0)


@njit(cache=True)
def add_constraint_force(f: FloatArray, x: FloatArray, bodies: IntArray, equations: IntArray, lam: FloatArray,
                         factor: float, free_row: BoolArray) -> None:
    """f[bodies[b, 3:]] += factor Φ_q,bᵀ λ_b (rows free_row only): the rigid bodies' share of
    Φ_qᵀλ, with Φ_q = jacobian(x[bodies]); equations (nb, 6) index λ."""
    for b in range(bodies.shape[0]):
        for k in range(EQUATIONS_PER_BODY):
            i, j = _PAIR_I[k], _PAIR_J[k]
            lk = factor * lam[equations[b, k]]
            for c in range(3):
                ri, rj = bodies[b, 3 + 3 * i + c], bodies[b, 3 + 3 * j + c]
                if i == j:
                    if free_row[ri]:
                        f[ri] += lk * x[ri]
                else:
                    if free_row[ri]:
                        f[ri] += lk * x[rj]
                    if free_row[rj]:
                        f[rj] += lk * x[ri]


def hessian(lam: FloatArray) -> FloatArray:
    """Σ_k λ_k ∂²Φ_k/∂e² : (nb, 9, 9) from the bodies' multipliers (nb, 6)."""
    H3 = np.zeros((lam.shape[0], 3, 3))
    for k, (i, j) in enumerate(PAIRS):
        H3[:, i, j] += lam[:, k]
        if i != j:
            H3[:, j, i] += lam[:, k]
    return np.einsum("bij,kl->bikjl", H3, np.eye(3)).reshape(-1, 9, 9)


def skew(v: Array) -> FloatArray:
    x, y, z = v
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


@njit(cache=True)
def _moment_force(q, moment):
    """(nb, 12): ½ M × e_k on the e_k rows."""
    nb = q.shape[0]
    f = np.zeros((nb, 12))
    for b in range(nb):
        m0, m1, m2 = moment[b, 0], moment[b, 1], moment[b, 2]
        for k in range(3):
            o = 3 + 3 * k
            e0, e1, e2 = q[b, o], q[b, o + 1], q[b, o + 2]
            f[b, o] = 0.5 * (m1 * e2 - m2 * e1)
            f[b, o + 1] = 0.5 * (m2 * e0 - m0 * e2)
            f[b, o + 2] = 0.5 * (m0 * e1 - m1 * e0)
    return f


def moment_force(q: FloatArray, moment: FloatArray, tangent: bool = True) -> tuple[FloatArray, FloatArray | None]:
    """Generalised force (nb, 12) of moments (nb, 3) and its derivative (nb, 12, 12)
    (None unless tangent)."""
    f = _moment_force(np.ascontiguousarray(q, dtype=float), np.ascontiguousarray(moment, dtype=float))
    if not tangent:
        return f, None
    K = np.zeros((q.shape[0], 12, 12))
    for b in range(q.shape[0]):           # bodies: a handful
        K[b, 3:, 3:] = np.kron(np.eye(3), 0.5 * skew(moment[b]))
    return f, K


@njit(cache=True)
def _cross_sum(q, v, weights):
    """Σ_ij w_ij e_i × ė_j per body (nb, 3), e from q, ė from v."""
    nb = q.shape[0]
    out = np.zeros((nb, 3))
    for b in range(nb):
        for i in range(3):
            a0, a1, a2 = q[b, 3 + 3 * i], q[b, 4 + 3 * i], q[b, 5 + 3 * i]
            for j in range(3):
                w = weights[b, i, j]
                if w == 0.0:
                    continue
                c0, c1, c2 = v[b, 3 + 3 * j], v[b, 4 + 3 * j], v[b, 5 + 3 * j]
                out[b, 0] += w * (a1 * c2 - a2 * c1)
                out[b, 1] += w * (a2 * c0 - a0 * c2)
                out[b, 2] += w * (a0 * c1 - a1 * c0)
    return out


@njit(cache=True)
def _angular_velocity(q, v):
    nb = q.shape[0]
    out = np.zeros((nb, 3))
    for b in range(nb):
        for k in range(3):
            o = 3 + 3 * k
            a0, a1, a2 = q[b, o], q[b, o + 1], q[b, o + 2]
            c0, c1, c2 = v[b, o], v[b, o + 1], v[b, o + 2]
            out[b, 0] += 0.5 * (a1 * c2 - a2 * c1)
            out[b, 1] += 0.5 * (a2 * c0 - a0 * c2)
            out[b, 2] += 0.5 * (a0 * c1 - a1 * c0)
    return out


def angular_velocity(q: FloatArray, v: FloatArray) -> FloatArray:
    """ω = ½ Σ e_k × ė_k (nb, 3)."""
    return _angular_velocity(np.ascontiguousarray(q, dtype=float), np.ascontiguousarray(v, dtype=float))


def angular_momentum(q: FloatArray, v: FloatArray, mass: FloatArray, J: FloatArray) -> FloatArray:
    """About the origin: m r × ṙ + Σ_ij J_ij e_i × ė_j, (nb, 3); J (nb, 3, 3)."""
    q, v = np.ascontiguousarray(q, dtype=float), np.ascontiguousarray(v, dtype=float)
    spin = _cross_sum(q, v, np.ascontiguousarray(J, dtype=float))
    r, rd = q[:, :3], v[:, :3]
    orbit = np.stack([r[:, 1] * rd[:, 2] - r[:, 2] * rd[:, 1], r[:, 2] * rd[:, 0] - r[:, 0] * rd[:, 2],
                      r[:, 0] * rd[:, 1] - r[:, 1] * rd[:, 0]], axis=1)
    return mass[:, None] * orbit + spin
