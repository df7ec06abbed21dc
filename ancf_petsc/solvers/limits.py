"""Limits of the solvers that the scene reader checks before anything runs (free of PETSc,
so that io/scene.py can import them without initialising PETSc)."""

__all__ = ["ALPHA2_RIGID_MAX_RHO"]

# TSALPHA2 enforces the rigid bodies' quadratic normality constraints at q_{n+α_f} only;
# the part of q_{n+1} normal to the constraint manifold then has an alternating mode that
# only ρ∞ < 1 damps (at ρ∞ = 1 |Φ(q_{n+1})| alternates between 1e-6 and 1e-9 from step
# to step; measured on a free asymmetric body, dt = 1e-3, 5 s: energy error 1.3e-5 at
# ρ∞ = 0.8, 2.6e-4 at 0.95, 7e-3 at 0.99, unbounded growth at 1).
ALPHA2_RIGID_MAX_RHO = 0.95
