"""Static equilibrium by SNES Newton over load steps, with automatic cut-back.

Load (or prescribed displacement) factor λ goes from 0 to 1 in `analysis.steps` equal
increments.  A diverged SNES solve restores the last converged state and halves the
increment, down to `analysis.min_increment`; after `max_cutbacks` consecutive halvings
or below that minimum the run stops with a clear failure, keeping every finished step.
After a converged increment in at most max_iterations/4 iterations the increment doubles
back towards the nominal one; a harder one keeps it.  Each step's Newton test is relative
to the step's own first residual (NewtonSolver._converged), whatever the predictor; under
prescribed motion to the increment of the driving force instead (NewtonSolver._yardstick).
"""
import math
from typing import Any, Callable, Optional, cast

import numpy as np

from petsc4py import PETSc

from .factor_failure import OutOfMemory, memory_failure
from .factor_memory import factor_memory_refusal
from .near_null_space import MULTIGRID_PCS, rigid_motion_space
from .problem import Checkpoint, StaticProblem
from .records import AnalysisFailure, Observer, StepRecord, reason_name_of
from .reuse import ReusePolicy, Work
from .settings import StaticSettings

__all__ = ["NewtonSolver", "PREDICTOR_CONTRACTION", "StaticNewton", "StepFailure", "newton_defaults", "run_static"]


# the first Newton correction from a predicted start must cut the residual at least by this
# factor, else the step restarts from the last converged state.  Measured first-correction
# ratios from accepted secant starts: 0.001-0.2 (Sze 3.1, 3.2, the Li 5.1 strips, 20 steps);
# from the starts that then diverge (refined Li 5.1, 10 steps): 0.94 and 1.3.
PREDICTOR_CONTRACTION = 0.5


class StepFailure(AnalysisFailure):
    """A static step that could not be converged after its cut-backs."""


def newton_defaults(settings: StaticSettings) -> dict[str, float]:
    """The static Newton's PETSc defaults from the scene's analysis table."""
    return {"snes_rtol": settings.tolerance, "snes_max_it": settings.max_iterations}


class NewtonSolver:
    """SNES on an Assembler at a given load factor; options prefix '' (plain -snes_*).

    The Jacobian callback applies the modified-Newton policy (reuse.py): it leaves the
    matrix as it is while the iteration contracts, and PETSc then keeps its factorisation
    (the matrix state did not change).  A -snes_lag_jacobian on the command line or in
    the scene's [petsc] table hands that decision to SNES: we then assemble whenever SNES
    asks."""

    def __init__(self, assembler: StaticProblem, settings: StaticSettings, work: Optional[Work] = None):
        self.asm = assembler
        self.load_factor = 0.0
        self.work = work if work is not None else Work()
        lagged = PETSc.Options().hasName("snes_lag_jacobian")      # SNES decides: assemble when asked
        self.policy = ReusePolicy.for_settings(settings, across_steps=False, policy="full" if lagged else None)
        self._fnorm_prev: Optional[float] = None
        self.snes = PETSc.SNES().create(comm=assembler.comm)
        self.f = assembler.x.duplicate()
        self.snes.setFunction(self._residual, self.f)
        self.snes.setJacobian(self._jacobian, assembler.J)
        self.snes.setFromOptions()
        if self.snes.getKSP().getPC().getType() in MULTIGRID_PCS:
            assembler.J.setNearNullSpace(rigid_motion_space(assembler, assembler.J))
        self.snes.setConvergenceTest(self._converged)
        # PETSc's step test (|δx| <= stol |x|: converged to round-off, where the residual's
        # floor lies above rtol times a small load) holds for a Newton step on the current
        # tangent only; after a correction on a kept matrix a small step says nothing (it
        # ended §5.1's modified Newton 1-4 % short), unless -snes_stol was asked for
        self.stol_always = PETSc.Options().hasName("snes_stol")
        self._fresh = False                # the last correction used a matrix built at its iterate
        self.reference: Optional[float] = None
        self.predicted = False             # the step starts from a predicted state
        self.predictor_rejected = False
        self._fnorm_start = 0.0
        self.residual_history: list[float] = []
        # displacement control: the step's driving force (see _yardstick)
        self.prescribed_motion = assembler.prescribes_motion
        self.converged_load_factor = 0.0   # λ at the last converged state
        self._start_forces: Optional[tuple[float, np.ndarray, float]] = None
        self._memory_checked = False
        self._refusal: Optional[str] = None       # the factorisation would not fit (factor_memory.py)

    def _residual(self, snes: Optional[PETSc.SNES], x: PETSc.Vec, f: PETSc.Vec) -> None:
        self.work.residuals += 1
        self.asm.residual(x, f, self.load_factor)

    def _jacobian(self, snes: PETSc.SNES, x: PETSc.Vec, J: PETSc.Mat, P: PETSc.Mat) -> None:
        fnorm = float(snes.getFunctionNorm())
        rate = fnorm / self._fnorm_prev if self._fnorm_prev else None
        self._fnorm_prev = fnorm
        self._fresh = self.policy.rebuild(None, rate)
        if self._fresh:
            self.asm.jacobian(x, J, self.load_factor)
            if not self._memory_checked:      # the first matrix: would its factorisation fit?
                self._memory_checked = True
                snes.getKSP().setOperators(J, P)
                self._refusal = factor_memory_refusal(snes.getKSP())
                if self._refusal:             # (it reaches solve() as a PETSc error: told there)
                    raise OutOfMemory(self._refusal)
            self.policy.built(None)
            self.work.jacobians += 1
            self.work.factorizations += 1
        else:
            self.policy.used()

    # (returns a PETSc.SNES.ConvergedReason value: ints at run time, the stub's class name for them)
    def _converged(self, snes: PETSc.SNES, its: int, norms: tuple[float, float, float]) -> Any:
        """PETSc's default test, but relative to the step's own first residual (self.reference,
        the residual at the last converged state under the new load factor), not to the
        residual at the predicted start: a good predictor makes that one tiny, and
        -snes_rtol times it lies below round-off (issue 13: the refined §5.1 strip's
        increments "diverged" after 25 iterations from a 0.6 % residual)."""
        xnorm, snorm, fnorm = norms
        rtol, atol, stol, max_it = snes.getTolerances()
        R = PETSc.SNES.ConvergedReason
        if its == 0:
            self._fnorm_start = fnorm
            if self.reference is None:
                self.reference = fnorm
                self._record_start_forces()
        if not math.isfinite(fnorm):
            return R.DIVERGED_FNORM_NAN  # type: ignore[attr-defined]  # (not in the stub)
        if fnorm <= atol:
            return R.CONVERGED_FNORM_ABS
        if fnorm <= rtol * self._yardstick():
            return R.CONVERGED_FNORM_RELATIVE
        if its == 1 and self.predicted and fnorm > PREDICTOR_CONTRACTION * self._fnorm_start:
            # Newton contracts at once from a start inside its basin; a first correction that
            # removes less than half the residual says the predicted start is outside it
            # (issue 13: the extrapolated positions and slopes of a rotating strip stretch it
            # by ~Δθ², past the yield strain, and the plastic tangent sends Newton away)
            self.predictor_rejected = True
            return R.DIVERGED_DTOL
        if its > 0 and (self._fresh or self.stol_always) and snorm <= stol * xnorm:
            return R.CONVERGED_SNORM_RELATIVE
        if its >= max_it:
            return R.DIVERGED_MAX_IT
        return R.ITERATING

    def _record_start_forces(self) -> None:
        """After the residual at the last converged state under the new load factor: its
        free rows' norm (the external load's increment) and the driven rows' reactions."""
        if self.prescribed_motion:
            R0 = self.asm.driving_reactions()
            self._start_forces = (self.asm.free_rows_norm(self.f), R0,
                                  math.sqrt(self.asm.global_sum(float(R0 @ R0))))

    def _yardstick(self) -> float:
        """What the step's residual is measured against.  Load control: the residual at the
        last converged state under the new load factor, |Δλ F_ext|.  Prescribed motion: the
        constraint rows of that residual hold s·Δq̄ (s = con_scale, the mean tangent diagonal,
        ~1e4-1e5 × |F| on the §5.1 strip), which made tolerance 1e-6 accept residual forces of
        1e-3 of the reaction; the analogue of |Δλ F_ext| is the increment of the force that
        drives the structure, the driven rows' reactions since the step's start, at the
        current iterate; and at least their average increment so far, (Δλ/λ₀)|R(λ₀)|, so
        that a limit point of the reaction (ΔR → 0) does not make the test unreachable (a
        time-averaged force, as Abaqus' q̃)."""
        if not self.prescribed_motion or self._start_forces is None:
            return cast(float, self.reference)       # (set at the step's first residual)
        free, R0, R0_norm = self._start_forces
        lam0 = self.converged_load_factor
        dR = self.asm.driving_reactions() - R0
        increment = math.sqrt(self.asm.global_sum(float(dR @ dR)))
        if lam0 > 0.0:
            increment = max(increment, (self.load_factor - lam0) / lam0 * R0_norm)
        return math.hypot(free, increment)

    def step_reference(self, x_start: PETSc.Vec, load_factor: float) -> float:
        """The residual norm at the last converged state under the new load factor: the
        yardstick of the step (what its first residual is without a predictor)."""
        self.load_factor = load_factor
        self._residual(None, x_start, self.f)
        self._record_start_forces()
        return cast(float, self.f.norm())

    def solve(self, x: PETSc.Vec, load_factor: float, reference: Optional[float] = None,
              converged_load_factor: float = 0.0) -> tuple[int, int]:
        """Newton from x (the constrained coordinates reach q̄(λ) in the first iteration).
        reference: the step's yardstick (step_reference) when x is a predicted state; None:
        x is the last converged state and its residual is the yardstick.
        converged_load_factor: λ at the last converged state (the average force increment of
        a displacement-controlled step, _yardstick)."""
        self.load_factor = load_factor
        self.converged_load_factor = converged_load_factor
        if reference is None:
            self._start_forces = None
        self.reference = reference
        self.predicted = reference is not None
        self.predictor_rejected = False
        self._fnorm_prev = None
        self.policy.new_step()
        self.snes.setConvergenceHistory(length=1000, reset=True)
        try:
            self.snes.solve(None, x)
        except PETSc.Error:
            if self._refusal:
                raise OutOfMemory(self._refusal) from None
            raise
        hist, _ = self.snes.getConvergenceHistory()
        self.residual_history = list(hist)
        its = self.snes.getIterationNumber()
        self.work.iterations += its
        if self.snes.getKSP().getType() != PETSc.KSP.Type.PREONLY:     # an iterative solver: its work
            self.work.krylov_solves += its
            self.work.krylov_iterations += int(self.snes.getLinearSolveIterations())
        reason = cast(int, self.snes.getConvergedReason())     # (an int; the stub names its class)
        if reason == PETSc.SNES.ConvergedReason.DIVERGED_LINEAR_SOLVE:
            memory = memory_failure(self.snes.getKSP())
            if memory is not None:             # a smaller step would factor the same matrix
                raise OutOfMemory(memory)
        if reason < 0:
            self.policy.invalidate()           # a cut-back follows: start it with a new matrix
        return reason, its


def run_static(analysis: StaticSettings, assembler: StaticProblem, observer: Observer, log: Callable[..., None] = print,
               work: Optional[Work] = None,
               singular: Optional[Callable[[PETSc.Vec, float], Optional[str]]] = None) -> tuple[int, int, bool]:
    """Drive λ from 0 to 1; observer(StepRecord) after each converged step (True stops).
    work: a reuse.Work that counts what the run spends; singular(x, λ): why the tangent at
    the start is singular, or None (asked when the first step fails, before any cut-back: a
    mechanism is then reported as what it is).  Returns (steps, iterations, stopped by the
    observer)."""
    newton = NewtonSolver(assembler, analysis, work)
    x = assembler.x
    assembler.start.copy(x)
    observer(StepRecord(0, 0.0, 0.0, 0, x, solver=newton))      # the start: history.csv's row 0
    x_prev, x_old = x.copy(), x.copy()
    nominal = 1.0 / analysis.steps
    lam, size = 0.0, nominal                 # size: the increment Newton allows now
    dlam_prev: Optional[float] = None
    step, cutbacks, total_its = 0, 0, 0
    predict = analysis.predictor == "secant"
    # the load factors landed on exactly: the equal steps k/steps and the kinks and jumps of
    # the loads' histories (λ is the pseudo-time of a static load's time function)
    targets = sorted({k / analysis.steps for k in range(1, analysis.steps + 1)} | set(assembler.breakpoints))
    while lam < 1.0 - 1e-12:
        while targets[0] <= lam + 1e-12:
            targets.pop(0)
        dlam = min(size, targets[0] - lam)
        landing = lam + dlam >= targets[0] - 1e-12
        x.copy(x_prev)
        reference = None
        if predict and dlam_prev:
            reference = newton.step_reference(x_prev, lam + dlam)
            # linear extrapolation of the last increment (free coordinates; the
            # constrained ones are set exactly by apply_constraints)
            x.axpy(dlam / dlam_prev, x_prev - x_old)  # type: ignore[operator]  # (Vec arithmetic: not in the stub)
        reason, its = newton.solve(x, lam + dlam, reference, converged_load_factor=lam)
        total_its += its
        if reason > 0:
            assembler.commit(x)            # plastic history only on a converged step
            x_prev.copy(x_old)
            lam = targets[0] if landing else lam + dlam
            dlam_prev = dlam
            step += 1
            cutbacks = 0
            if observer(StepRecord(step, lam, lam, its, x, solver=newton)):
                return step, total_its, True
            if its <= max(analysis.max_iterations // 4, 1):
                # regain the nominal increment only as Newton allows: double after an easy
                # step (at most a quarter of max_iterations), keep it after a harder one
                size = min(nominal, 2.0 * size)
            continue
        # diverged: restore and cut back (the committed history was never touched)
        x_prev.copy(x)
        if newton.predictor_rejected:
            # the same increment again from the last converged state, and so on for the rest
            # of the run (a predictor that failed once here fails at the next equal step too)
            predict = False
            log(f"step {step + 1}: the secant-predicted start: its first Newton correction did not halve the residual; "
                f"this and the following steps start from the last converged state")
            continue
        reason_name = reason_name_of(PETSc.SNES.ConvergedReason, reason)
        if step == 0 and cutbacks == 0 and singular is not None:
            why = singular(x, lam)
            if why is not None:
                raise StepFailure(f"step 1 (load factor {lam:.6g} -> {lam + dlam:.6g}) did not converge "
                                  f"({reason_name}): {why}")
        cutbacks += 1
        if cutbacks > analysis.max_cutbacks or dlam / 2 < analysis.min_increment:
            raise StepFailure(f"step {step + 1} (load factor {lam:.6g} -> {lam + dlam:.6g}) did not converge "
                              f"({reason_name}) after {cutbacks - 1} cut-backs; the minimum increment is "
                              f"{analysis.min_increment:g}")
        log(f"step {step + 1}: SNES {reason_name} at load factor {lam + dlam:.6g}; cutting the increment "
            f"to {dlam / 2:.4g}")
        size = dlam / 2
    return step, total_its, False


class StaticNewton:
    """The static Newton over load steps (run_static) as a problem.Solver."""

    def __init__(self, problem: StaticProblem, settings: StaticSettings, log: Callable[..., None] = print,
                 work: Optional[Work] = None,
                 singular: Optional[Callable[[PETSc.Vec, float], Optional[str]]] = None):
        self.problem, self.settings, self.log, self.work = problem, settings, log, work
        self.singular = singular

    def run(self, observer: Observer, resume: Optional[Checkpoint] = None) -> tuple[int, int, bool]:
        if resume is not None:
            raise ValueError("a static analysis is not continued from a checkpoint")
        return run_static(self.settings, self.problem, observer, log=self.log, work=self.work,
                          singular=self.singular)
