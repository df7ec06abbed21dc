"""The interface the solvers are written against (docs/architecture.md).

`assembly.assembler.Assembler` implements both protocols; the analytic models of
tests/test_arclength.py implement StaticProblem in a few lines.  Vectors are PETSc Vecs
in the problem's layout (`x.duplicate()`), matrices PETSc Mats on its pattern.
"""
from typing import Any, Protocol, Sequence

import numpy as np


class StaticProblem(Protocol):
    x: Any                    # a vector of the layout (work vector of the solvers)
    X0: Any                   # the reference coordinates
    J: Any                    # the Jacobian matrix (values set by jacobian)

    def residual(self, x, f, load_factor: float, force=None) -> None:
        """f := F_int(x) - λ F_ext (or - force), held rows replaced by s (x - x̄(λ))."""

    def jacobian(self, x, J, load_factor: float) -> None:
        """J := ∂f/∂x at x, assembled."""

    def load_vector(self, x, v) -> None:
        """v := -∂f/∂λ at x (the arc-length method's tangent load)."""

    def force_scale(self, load_factor: float, force=None) -> float:
        """The size of the forces in equilibrium after the last residual (convergence
        tests are relative to it)."""

    def commit(self, x) -> None:
        """x is a converged state: commit the material history."""

    # the static Newton's yardstick under prescribed motion (solvers/static.py)
    prescribes_motion: bool   # some held coordinate moves with λ (not only supports)

    def driving_reactions(self) -> np.ndarray:
        """This rank's reactions on the rows of prescribed motion, after the last residual."""

    def free_rows_norm(self, f) -> float:
        """|f| over the rows that are not held (global)."""

    def global_sum(self, local: float) -> float:
        """Σ over the ranks of a float."""

    def arclength_metric(self) -> Any:
        """The diagonal weights of the arc-length norm, as a vector."""

    def mean_selector(self, nodes: Sequence[int], slot: int) -> Any:
        """The vector c with cᵀx = mean of `slot` over `nodes` (displacement control)."""


class DynamicAssembly(StaticProblem, Protocol):
    comm: Any
    owned: tuple              # (first, last + 1) global coordinate owned by this rank
    con_local: np.ndarray     # held coordinates, owned-local indices
    con_scale: float          # weight of the held rows
    rigid: list               # this rank's rigid bodies (the last rank owns them)
    rigid_local: np.ndarray   # (nb, 12) owned-local natural coordinates of those bodies
    moments: list             # this rank's moments on rigid bodies
    blocks: list              # this rank's element blocks (history_state, restore_history)
    model: Any                # the discrete model (loads by time function, joints, V0)

    def tangent_values(self, x, load_factor: float) -> np.ndarray:
        """The tangent at x as values on the COO pattern (not assembled)."""

    def mass_values(self) -> np.ndarray:
        """The constant consistent mass on the COO pattern (held rows zero)."""

    def matrix_from_values(self, values: np.ndarray, drop_zeros: bool = False) -> Any:
        """A new matrix on the pattern holding `values` (drop_zeros: on their nonzeros)."""

    def coo_pattern(self) -> tuple:
        """(rows, cols, (local rows, global size)) of the pattern."""

    def with_held_diagonal(self, values: np.ndarray, diagonal: float) -> np.ndarray:
        """A copy of `values` whose held rows carry `diagonal`."""

    def add_rigid_values(self, values: np.ndarray, block) -> np.ndarray:
        """values += the rigid bodies' (nb, 12, 12) block, held rows kept."""

    def moment_forces(self, x, tangent: bool = True) -> tuple:
        """The rigid bodies' moment forces (nb, 12) at x and their derivatives (or None)."""

    def set_moment_factors(self, factors: Sequence[float]) -> None:
        """The moments' time-function values φ_k(t)."""
