"""PETSc's own arc-length continuation (SNESNEWTONAL) as an alternative driver.

`analysis.driver = "petsc"`: one SNESSolve runs the whole continuation with PETSc's
implementation (Ritto-Corrêa & Camotim exact correction with partial updates by
default).  We give it the residual R(q, λ) with λ from SNESNewtonALGetLoadParameter
and the tangent load -∂R/∂λ, and a convergence test that (1) applies the same force
yardstick as our driver, (2) on each converged increment commits the plastic history,
records the increment and (3) ends the run with SNES_DIVERGED_USER when the stop
criterion is met (distinguished from a real failure here).

Differences to ours (docs/theory/arclength.md): a fixed step size (-snes_newtonal_step_size, set from
`arc_length` or from `initial_load_factor` by the tangent predictor), the plain
Euclidean norm of all coordinates (slopes unscaled; petsc4py exposes no diagonal
scaling), no cut-back of a failed increment.  Any -snes_newtonal_* option overrides.
"""
import math
from dataclasses import dataclass
from typing import Any, Callable, Optional, cast

from petsc4py import PETSc

from .arclength import ArcLengthFailure
from .options import OptionsScope
from .problem import ArcLengthProblem, Checkpoint
from .records import Observer, StepRecord
from .reuse import Work
from .settings import ArcLengthSettings

__all__ = ["NewtonAL", "run_newtonal"]


@dataclass
class _Progress:
    step: int = 0               # increments converged
    its_at_last: int = 0        # SNES iterations at the last converged increment
    stopped: bool = False       # by the observer
    arc: float = 0.0            # accumulated arc length


def run_newtonal(analysis: ArcLengthSettings, problem: ArcLengthProblem, observer: Observer,
                 log: Callable[..., None] = print, work: Optional[Work] = None) -> tuple[int, int, bool]:
    """work: a reuse.Work that counts what the run spends (SNES decides the Jacobians)."""
    s = analysis
    work = work if work is not None else Work()
    snes = PETSc.SNES().create(comm=problem.J.getComm())
    x = problem.x
    problem.start.copy(x)
    observer(StepRecord(0, 0.0, 0.0, 0, x))                     # the start: history.csv's row 0
    f = x.duplicate()

    def lam() -> float:
        return snes.getNewtonALLoadParameter()

    def residual(snes_: PETSc.SNES, X: PETSc.Vec, F: PETSc.Vec) -> None:
        work.residuals += 1
        problem.residual(X, F, lam())

    def jacobian(snes_: PETSc.SNES, X: PETSc.Vec, J: PETSc.Mat, P: PETSc.Mat) -> None:
        work.jacobians += 1
        work.factorizations += 1
        problem.jacobian(X, J, lam())

    snes.setFunction(residual, f)
    snes.setJacobian(jacobian, problem.J)
    if s.arc_length:
        step = s.arc_length
    else:
        # the step giving the initial load factor with the tangent predictor (Euclidean norm)
        problem.jacobian(x, problem.J, 0.0)
        work.jacobians += 1
        work.factorizations += 1
        ksp = PETSc.KSP().create(comm=problem.J.getComm())
        ksp.setOperators(problem.J)
        ksp.setFromOptions()
        v, dq = x.duplicate(), x.duplicate()
        problem.load_vector(x, v)
        ksp.solve(v, dq)
        step = abs(cast(float, s.initial_load_factor)) * cast(float, dq.norm())
        ksp.destroy()
    defaults = {"snes_type": "newtonal", "snes_newtonal_step_size": step, "snes_newtonal_psisq": 0.0,
                "snes_newtonal_lambda_max": 1e300, "snes_newtonal_max_continuation_steps": s.max_steps,
                "snes_max_it": s.max_iterations}
    with OptionsScope().insert(defaults):
        snes.setFromOptions()
    # type-specific: only after the type is set
    snes.setNewtonALFunction(lambda snes_, X, Q: problem.load_vector(X, Q))

    state = _Progress()

    # (returns a PETSc.SNES.ConvergedReason value: ints at run time, the stub's class name for them)
    def converged(snes_: PETSc.SNES, it: int, norms: tuple[float, float, float]) -> Any:
        xnorm, ynorm, fnorm = norms
        if not math.isfinite(fnorm):
            return PETSc.SNES.ConvergedReason.DIVERGED_FNORM_NAN  # type: ignore[attr-defined]  # (not in the stub)
        if it == state.its_at_last:          # the predictor's residual: iterate
            return PETSc.SNES.ConvergedReason.ITERATING
        ref = problem.force_scale(lam())
        if fnorm > s.tolerance * max(ref, 1e-300):
            return PETSc.SNES.ConvergedReason.ITERATING
        state.step += 1
        state.arc += step
        record = StepRecord(state.step, state.arc, lam(), it - state.its_at_last, snes_.getSolution())
        state.its_at_last = it
        problem.commit(snes_.getSolution())
        if observer(record):
            state.stopped = True
            return PETSc.SNES.ConvergedReason.DIVERGED_USER
        return PETSc.SNES.ConvergedReason.CONVERGED_FNORM_ABS

    snes.setConvergenceTest(converged)
    snes.solve(None, x)
    reason: int = snes.getConvergedReason()  # type: ignore[assignment]  # an int (the stub: the enum)
    total = snes.getIterationNumber()
    work.iterations += total
    snes.destroy()
    if state.stopped:
        return state.step, total, True
    if reason < 0:
        raise ArcLengthFailure(f"SNESNEWTONAL stopped after {state.step} increments: reason {reason}")
    return state.step, total, False


class NewtonAL:
    """SNESNEWTONAL's continuation (run_newtonal) as a problem.Solver."""

    def __init__(self, problem: ArcLengthProblem, settings: ArcLengthSettings, log: Callable[..., None] = print,
                 work: Optional[Work] = None):
        self.problem, self.settings, self.log, self.work = problem, settings, log, work

    def run(self, observer: Observer, resume: Optional[Checkpoint] = None) -> tuple[int, int, bool]:
        if resume is not None:
            raise ValueError("an arc-length analysis is not continued from a checkpoint")
        return run_newtonal(self.settings, self.problem, observer, log=self.log, work=self.work)
