"""Rigid bodies in natural coordinates (García de Jalón): q_b = [r, e1, e2, e3], the centre of
mass and the three body axes (12 coordinates), tied by six quadratic equations

    Φ_b = [½(e1·e1 - 1), ½(e2·e2 - 1), ½(e3·e3 - 1), e1·e2, e2·e3, e3·e1] = 0.

A material point at body coordinates x sits at r + Σ x_k e_k, so the kinetic energy is
½ m ṙ·ṙ + ½ Σ_ij J_ij ė_i·ė_j with J = ∫ρ x xᵀ = ½ tr(I) 1 - I (I the inertia tensor about
the centre in body axes): a constant mass matrix, as the ANCF shells have.  A moment M
(global axes) does the virtual work M·δθ with δθ = ½ Σ e_k × δe_k, so its generalised
force on e_k is ½ M × e_k; the angular velocity is ω = ½ Σ e_k × ė_k.  Arrays run over
all bodies at once (shapes (nb, ...)); no PETSc here.
"""
import numpy as np

EQUATIONS_PER_BODY = 6
PAIRS = ((0, 0), (1, 1), (2, 2), (0, 1), (1, 2), (2, 0))


def mass_matrix(mass, inertia):
    """(12, 12) constant mass matrix of one body."""
    inertia = np.asarray(inertia, float)
    J = 0.5 * np.trace(inertia) * np.eye(3) - inertia
    M = np.zeros((12, 12))
    M[:3, :3] = mass * np.eye(3)
    M[3:, 3:] = np.kron(J, np.eye(3))
    return M


def cross(a, b):
    """a × b over the last axis of broadcastable (..., 3) arrays (np.cross costs ~20x
    more on the few-body arrays of every residual)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def axes(q):
    """(nb, 12) -> (nb, 3, 3) with axes[:, k] = e_k."""
    return q[:, 3:].reshape(-1, 3, 3)


def residual(q):
    """Φ (nb, 6)."""
    e = axes(q)
    out = np.empty((q.shape[0], EQUATIONS_PER_BODY))
    for k, (i, j) in enumerate(PAIRS):
        d = (e[:, i] * e[:, j]).sum(axis=1)
        out[:, k] = 0.5 * (d - 1.0) if i == j else d
    return out


def jacobian(q):
    """∂Φ/∂(e1, e2, e3): (nb, 6, 9) (the r columns are zero)."""
    e = axes(q)
    G = np.zeros((q.shape[0], EQUATIONS_PER_BODY, 3, 3))
    for k, (i, j) in enumerate(PAIRS):
        if i == j:
            G[:, k, i] = e[:, i]
        else:
            G[:, k, i] = e[:, j]
            G[:, k, j] = e[:, i]
    return G.reshape(-1, EQUATIONS_PER_BODY, 9)


def velocity_term(v):
    """Φ̈ - Φ_q q̈ = (Φ_q q̇)_q q̇ (nb, 6): ė_k·ė_k for the normality, 2 ė_i·ė_j for the
    orthogonality equations (the acceleration-level right-hand side is its negative)."""
    ed = axes(v)
    out = np.empty((v.shape[0], EQUATIONS_PER_BODY))
    for k, (i, j) in enumerate(PAIRS):
        d = (ed[:, i] * ed[:, j]).sum(axis=1)
        out[:, k] = d if i == j else 2.0 * d
    return out


def hessian(lam):
    """Σ_k λ_k ∂²Φ_k/∂e² : (nb, 9, 9) from the bodies' multipliers (nb, 6)."""
    H3 = np.zeros((lam.shape[0], 3, 3))
    for k, (i, j) in enumerate(PAIRS):
        H3[:, i, j] += lam[:, k]
        if i != j:
            H3[:, j, i] += lam[:, k]
    return np.einsum("bij,kl->bikjl", H3, np.eye(3)).reshape(-1, 9, 9)


def skew(v):
    x, y, z = v
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def moment_force(q, moment, tangent=True):
    """Generalised force (nb, 12) of moments (nb, 3) and its derivative (nb, 12, 12)
    (None unless tangent)."""
    e = axes(q)
    f = np.zeros((q.shape[0], 12))
    f[:, 3:] = 0.5 * cross(moment[:, None, :], e).reshape(-1, 9)
    if not tangent:
        return f, None
    K = np.zeros((q.shape[0], 12, 12))
    for b in range(q.shape[0]):           # bodies: a handful
        K[b, 3:, 3:] = np.kron(np.eye(3), 0.5 * skew(moment[b]))
    return f, K


def angular_velocity(q, v):
    """ω = ½ Σ e_k × ė_k (nb, 3)."""
    return 0.5 * cross(axes(q), axes(v)).sum(axis=1)


def angular_momentum(q, v, mass, J):
    """About the origin: m r × ṙ + Σ_ij J_ij e_i × ė_j, (nb, 3); J (nb, 3, 3)."""
    e, ed = axes(q), axes(v)
    spin = np.einsum("bij,bijl->bl", J, cross(e[:, :, None, :], ed[:, None, :, :]))
    return mass[:, None] * cross(q[:, :3], v[:, :3]) + spin
