"""Modified Newton: when an iteration matrix (and its factorisation) is kept, and when it
is rebuilt (issue "fast stepping"; docs/theory/newton_policy.md).

Defaults: "modified" in dynamics (generalized-α), "full" in statics and arc length
(measured in bench/stepping.md: there the gain was small, and a kept matrix's small
corrections can pass SNES's step-size test -snes_stol before the residual has converged,
and stall near a snap-back).  `analysis.newton = "modified"` keeps the factored iteration matrix across
iterations and steps and rebuilds it at the current iterate when

- there is none yet, or what it was built for changed: the time step h (its mass and
  scaling terms), a cut-back, a restart, the initial-acceleration solve;
- the iteration does not contract fast enough: |r_k| / |r_{k-1}| above
  `analysis.max_contraction` (default 0.25) — yielding that changes the tangent, a
  large rotation since the matrix was built;
- the residual grew after a correction with a kept matrix (the correction is undone
  first: a stale matrix must never push an iterate off);
- a step has spent `analysis.max_iterations // 2` iterations on one matrix;
- statics and arc length: a new load increment (its matrix is the tangent at the
  predicted state, as the increments are large; dynamics keeps it across steps, whose
  states differ little).

`"full"` rebuilds it at every iteration (Newton's method, the paper's).  The
convergence tests are the same for both; with a kept matrix the correction-size test
is sharpened by the observed contraction rate ρ (the distance to the solution is at
most |δq| ρ / (1 - ρ), Kantorovich / Deuflhard), never loosened.

`Work` counts what a run spent, failed attempts included: Newton iterations, residual
and Jacobian evaluations, and factorisations (new matrices handed to the linear solver).
"""
from dataclasses import dataclass
from typing import Hashable, Optional

from .settings import NewtonSettings

__all__ = ["POLICIES", "ReusePolicy", "Work", "error_factor"]

POLICIES = ("modified", "full")


@dataclass
class Work:
    iterations: int = 0            # Newton corrections computed (failed steps included)
    residuals: int = 0             # residual evaluations
    jacobians: int = 0             # tangent / iteration-matrix evaluations
    factorizations: int = 0        # new matrices handed to the linear solver (numeric factorisations)
    solver_fallbacks: int = 0      # the linear solver replaced during the run (a zero pivot: sequential_lu.py)
    krylov_solves: int = 0         # iterative solves (saddle.py: the eliminated multipliers' columns included)
    krylov_iterations: int = 0     # their Krylov iterations
    # why MUMPS took the first matrix out of core (saddle.py), for run.json's "dynamic"; not a count
    out_of_core: Optional[str] = None

    def as_dict(self) -> dict[str, int]:
        counts = {"newton_iterations": self.iterations, "residual_evaluations": self.residuals,
                  "jacobian_evaluations": self.jacobians, "factorizations": self.factorizations}
        if self.solver_fallbacks:
            counts["linear_solver_fallbacks"] = self.solver_fallbacks
        if self.krylov_solves:
            counts["krylov_solves"], counts["krylov_iterations"] = self.krylov_solves, self.krylov_iterations
        return counts


class ReusePolicy:
    """Decides, iteration by iteration, whether the iteration matrix is rebuilt.

    key: what the matrix depends on besides the iterate (the time step h); a different key
    forces a rebuild.  `invalidate()` after anything that changes the problem (a cut-back,
    a restart, another matrix in the same solver)."""

    def __init__(self, policy: str = "modified", max_contraction: float = 0.25, max_age: int = 10,
                 across_steps: bool = True):
        if policy not in POLICIES:
            raise ValueError(f"unknown Newton policy {policy!r} ({', '.join(POLICIES)})")
        self.policy, self.max_contraction, self.max_age = policy, max_contraction, max_age
        self.across_steps = across_steps   # False: each step starts with a new matrix (statics)
        self.key: Hashable = None
        self.valid, self.age = False, 0

    @classmethod
    def for_settings(cls, settings: NewtonSettings, across_steps: bool = True,
                     policy: Optional[str] = None) -> "ReusePolicy":
        """The policy of an analysis' settings (newton, max_contraction; at most
        max_iterations // 2 iterations on one matrix); policy overrides settings.newton."""
        return cls(policy or settings.newton, settings.max_contraction, max(settings.max_iterations // 2, 1),
                   across_steps)

    @property
    def modified(self) -> bool:
        return self.policy == "modified"

    def invalidate(self) -> None:
        self.valid = False

    def rebuild(self, key: Hashable, rate: Optional[float] = None) -> bool:
        """True if the matrix must be rebuilt before the next correction; rate = |r_k| /
        |r_{k-1}| of the correction just made (None at a step's first iteration)."""
        if not self.modified or not self.valid or key != self.key:
            return True
        if rate is not None and rate > self.max_contraction:
            return True
        return self.age >= self.max_age

    def built(self, key: Hashable) -> None:
        self.key, self.valid, self.age = key, True, 0

    def used(self) -> None:
        self.age += 1

    def new_step(self) -> None:
        self.age = 0
        if not self.across_steps:
            self.valid = False


def error_factor(rate: float) -> float:
    """ρ / (1 - ρ), at least 1 (ρ capped at 0.99): the factor by which the last correction
    bounds the distance to the solution when the matrix was kept (the module's docstring)."""
    r = min(rate, 0.99)
    return max(r / (1.0 - r), 1.0)
