"""The interfaces the solvers are written against (docs/architecture.md).

Each solver takes the smallest of these that it needs, and is typed against it; mypy
checks them (scripts/test) and tests/protocol_conformance.py states which classes
implement which:

- `ArcLengthProblem`: what Crisfield's driver (arclength.py) and SNESNEWTONAL
  (newtonal.py) use; the analytic models of tests/test_arclength.py implement it.
- `PathMeasures`: the arc length's accuracy measures (plastic work and plastic strain of
  an increment); `NO_PATH_MEASURES` for problems without plasticity.
- `StaticProblem`: the static Newton's (static.py).
- `Solver`: what every analysis' solver is, built from (problem, settings) and run with an
  observer: `StaticNewton`, `CrisfieldArcLength`, `NewtonAL`, `GeneralizedAlphaSolver`,
  `Alpha2` (analyses.py holds one of them per analysis).
- `DynamicAssembly`: what generalized-α and TSALPHA2 (dynamic.py, alpha2.py) use of the
  discrete problem; `Checkpoint`: what they read of a checkpoint to continue from
  (io/restart.Checkpoint implements it).

`assembly.assembler.Assembler` implements all four.  Vectors are PETSc Vecs in the
problem's layout (`x.duplicate()`), matrices PETSc Mats on its pattern.  Arguments are
positional-only: an implementation may name them as it likes.
"""
from typing import Any, Callable, Optional, Protocol, Sequence

import numpy as np
from petsc4py import PETSc

from .records import Observer

__all__ = ["ArcLengthProblem", "PathMeasures", "NoPathMeasures", "NO_PATH_MEASURES", "StaticProblem",
           "DynamicAssembly", "Checkpoint", "Solver"]


class ArcLengthProblem(Protocol):
    x: PETSc.Vec              # a vector of the layout (work vector of the solvers)
    X0: PETSc.Vec             # the reference coordinates
    start: PETSc.Vec          # the state the analysis starts from (X0, or where the one before ended)

    @property
    def J(self) -> PETSc.Mat:
        """The Jacobian matrix (values set by jacobian)."""

    def residual(self, x: PETSc.Vec, f: PETSc.Vec, load_factor: float, /) -> None:
        """f := F_int(x) - λ F_ext, held rows replaced by s (x - x̄(λ))."""

    def jacobian(self, x: PETSc.Vec, J: PETSc.Mat, load_factor: float, /) -> None:
        """J := ∂f/∂x at x, assembled."""

    def load_vector(self, x: PETSc.Vec, v: PETSc.Vec, /) -> None:
        """v := -∂f/∂λ at x (the arc-length method's tangent load)."""

    def force_scale(self, load_factor: float, /) -> float:
        """The size of the forces in equilibrium after the last residual (convergence
        tests are relative to it)."""

    def commit(self, x: PETSc.Vec, /) -> None:
        """x is a converged state: commit the material history."""

    def arclength_metric(self) -> PETSc.Vec:
        """The diagonal weights of the arc-length norm, as a vector."""


class PathMeasures(Protocol):
    def dissipation(self, x: PETSc.Vec, /) -> float:
        """The plastic work of the increment from the committed state to x (global)."""

    def plastic_strain_increment(self, x: PETSc.Vec, /) -> float:
        """The largest effective plastic strain increment from the committed state to x."""


class NoPathMeasures:
    """The measures of a problem without plasticity: nothing dissipates, nothing yields."""

    def dissipation(self, x: PETSc.Vec, /) -> float:
        return 0.0

    def plastic_strain_increment(self, x: PETSc.Vec, /) -> float:
        return 0.0


NO_PATH_MEASURES = NoPathMeasures()


class StaticProblem(Protocol):
    x: PETSc.Vec
    X0: PETSc.Vec
    start: PETSc.Vec          # the state the analysis starts from
    rigid_motions: Callable[[], np.ndarray]      # () -> (6, owned): a multigrid's near null space
    comm: PETSc.Comm
    prescribes_motion: bool   # some held coordinate moves with λ (not only supports)
    breakpoints: list[float]  # load factors in (0, 1) where a load's history has a kink or jump

    @property
    def J(self) -> PETSc.Mat:
        """The Jacobian matrix."""

    def residual(self, x: PETSc.Vec, f: PETSc.Vec, load_factor: float, /) -> None:
        """f := F_int(x) - F_ext(λ) (λ F_ext, or each load group's φ_k(λ) F_k), held rows
        replaced by s (x - x̄(λ))."""

    def jacobian(self, x: PETSc.Vec, J: PETSc.Mat, load_factor: float, /) -> None:
        """J := ∂f/∂x at x, assembled."""

    def commit(self, x: PETSc.Vec, /) -> None:
        """x is a converged state: commit the material history."""

    def driving_reactions(self) -> np.ndarray:
        """This rank's reactions on the rows of prescribed motion, after the last residual."""

    def free_rows_norm(self, f: PETSc.Vec, /) -> float:
        """|f| over the rows that are not held (global)."""

    def global_sum(self, local: float, /) -> float:
        """Σ over the ranks of a float."""


class DynamicAssembly(Protocol):
    x: PETSc.Vec
    X0: PETSc.Vec
    start: PETSc.Vec          # the state the analysis starts from
    start_velocity: np.ndarray     # the owned velocities it starts with (the scene's initial motion)
    comm: PETSc.Comm
    owned: tuple[int, int]              # (first, last + 1) global coordinate owned by this rank
    con_local: np.ndarray     # held coordinates, owned-local indices
    con_scale: float          # weight of the held rows
    rigid: list[Any]               # this rank's rigid bodies (the last rank owns them)
    rigid_local: np.ndarray   # (nb, 12) owned-local natural coordinates of those bodies
    moments: list[Any]             # this rank's moments on rigid bodies
    follower_factors: np.ndarray   # φ_k(t) of each follower load (pressures), set in place by dynamics
    blocks: list[Any]              # this rank's element blocks (history_state, restore_history)
    model: Any                # the discrete model (loads by time function, joints, V0)
    event_assembly: Any       # the PETSc.Log.Event of -log_view's ANCFAssembly
    reaction: PETSc.Vec       # the internal forces on the held rows after the last residual
    # () -> (6, owned): the rigid-body motions, held coordinates zero (a multigrid's near null space)
    rigid_motions: Callable[[], np.ndarray]

    def residual(self, x: PETSc.Vec, f: PETSc.Vec, load_factor: float, /, force: Optional[PETSc.Vec] = None,
                 moduli: bool = True) -> None:
        """f := F_int(x) - λ F_ext (or - force), held rows replaced by s (x - x̄(λ)); moduli:
        keep the section moduli at x for a tangent there (a kept matrix rarely needs them)."""

    def commit(self, x: PETSc.Vec, /) -> None:
        """x is a converged state: commit the material history."""

    def tangent_values(self, x: PETSc.Vec, load_factor: float, /) -> np.ndarray:
        """The tangent at x as values on the COO pattern (not assembled)."""

    def mass_values(self) -> np.ndarray:
        """The constant consistent mass on the COO pattern (held rows zero)."""


    def matrix_from_values(self, values: np.ndarray, /, drop_zeros: bool = False) -> PETSc.Mat:
        """A new matrix on the pattern holding `values` (drop_zeros: on their nonzeros)."""

    def coo_pattern(self) -> tuple[Any, ...]:
        """(rows, cols, (local rows, global size)) of the pattern."""

    def with_held_diagonal(self, values: np.ndarray, diagonal: float, /) -> np.ndarray:
        """A copy of `values` whose held rows carry `diagonal`."""

    def add_rigid_values(self, values: np.ndarray, block: Any, pair_block: Any = None, /) -> np.ndarray:
        """values += the rigid bodies' (nb, 12, 12) block (and the (npairs, 2, 12, 12) cross
        blocks of bodies a joint couples), held rows kept."""

    def moment_forces(self, x: PETSc.Vec, /, tangent: bool = True) -> tuple[Any, ...]:
        """The rigid bodies' moment forces (nb, 12) at x and their derivatives (or None)."""

    def set_moment_factors(self, factors: Sequence[float], /) -> None:
        """The moments' time-function values φ_k(t)."""


class Checkpoint(Protocol):
    meta: dict[str, Any]      # time, next_dt, step of the checkpointed state

    def read(self, name: str, local_size: Optional[int], /) -> np.ndarray:
        """This rank's part of a saved array (local_size None: the whole array)."""

    def read_or(self, name: str, local_size: Optional[int], default: Any, /) -> Any:
        """read(), or default where the checkpoint has no such array."""


class Solver(Protocol):
    def run(self, observer: Observer, resume: Optional[Checkpoint] = None, /) -> tuple[int, int, bool]:
        """Run the analysis: observer(StepRecord) after each converged step (True stops it);
        resume: a checkpoint to continue from (dynamics).  Returns (steps, iterations,
        stopped by the observer); raises its AnalysisFailure when a step cannot be converged."""
