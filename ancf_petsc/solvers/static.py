"""Static equilibrium by SNES Newton over load steps, with automatic cut-back.

Load (or prescribed displacement) factor λ goes from 0 to 1 in `analysis.steps` equal
increments.  A diverged SNES solve restores the last converged state and halves the
increment, down to `analysis.min_increment`; after `max_cutbacks` consecutive halvings
or below that minimum the run stops with a clear failure, keeping every finished step.
After a successful increment the nominal increment is regained step by step (doubling).
"""
from petsc4py import PETSc

from .options import reason_name_of
from .records import StepRecord


class StepFailure(RuntimeError):
    pass


def newton_defaults(settings):
    """The static Newton's PETSc defaults from the scene's analysis table."""
    return {"snes_rtol": settings.tolerance, "snes_max_it": settings.max_iterations}


class NewtonSolver:
    """SNES on an Assembler at a given load factor; options prefix '' (plain -snes_*)."""

    def __init__(self, assembler):
        self.asm = assembler
        self.load_factor = 0.0
        self.snes = PETSc.SNES().create(comm=assembler.comm)
        self.f = assembler.x.duplicate()
        self.snes.setFunction(lambda snes, x, f: self.asm.residual(x, f, self.load_factor), self.f)
        self.snes.setJacobian(lambda snes, x, J, P: self.asm.jacobian(x, J, self.load_factor), assembler.J)
        self.snes.setFromOptions()
        self.residual_history = []

    def solve(self, x, load_factor):
        """Newton from x (the constrained coordinates reach q̄(λ) in the first iteration)."""
        self.load_factor = load_factor
        self.snes.setConvergenceHistory(length=1000, reset=True)
        self.snes.solve(None, x)
        hist, _ = self.snes.getConvergenceHistory()
        self.residual_history = list(hist)
        return self.snes.getConvergedReason(), self.snes.getIterationNumber()


def run_static(analysis, assembler, observer, log=print):
    """Drive λ from 0 to 1; observer(StepRecord) after each converged step (True stops).
    Returns (steps, iterations, stopped by the observer)."""
    newton = NewtonSolver(assembler)
    x = assembler.x
    assembler.X0.copy(x)
    x_prev, x_old = x.copy(), x.copy()
    nominal = 1.0 / analysis.steps
    lam, dlam, dlam_prev = 0.0, nominal, None
    step, cutbacks, total_its = 0, 0, 0
    while lam < 1.0 - 1e-12:
        dlam = min(dlam, 1.0 - lam)
        x.copy(x_prev)
        if analysis.predictor == "secant" and dlam_prev:
            # linear extrapolation of the last increment (free coordinates; the
            # constrained ones are set exactly by apply_constraints)
            x.axpy(dlam / dlam_prev, x_prev - x_old)
        reason, its = newton.solve(x, lam + dlam)
        total_its += its
        if reason > 0:
            assembler.commit(x)            # plastic history only on a converged step
            x_prev.copy(x_old)
            lam += dlam
            dlam_prev = dlam
            step += 1
            cutbacks = 0
            if observer(StepRecord(step, lam, lam, its, x, solver=newton)):
                return step, total_its, True
            dlam = min(nominal, 2.0 * dlam)
            continue
        # diverged: restore and cut back (the committed history was never touched)
        x_prev.copy(x)
        cutbacks += 1
        reason_name = reason_name_of(PETSc.SNES.ConvergedReason, reason)
        if cutbacks > analysis.max_cutbacks or dlam / 2 < analysis.min_increment:
            raise StepFailure(f"step {step + 1} (load factor {lam:.6g} -> {lam + dlam:.6g}) did not converge "
                              f"({reason_name}) after {cutbacks - 1} cut-backs; the minimum increment is "
                              f"{analysis.min_increment:g}")
        log(f"step {step + 1}: SNES {reason_name} at load factor {lam + dlam:.6g}; cutting the increment "
            f"to {dlam / 2:.4g}")
        dlam /= 2
    return step, total_its, False
