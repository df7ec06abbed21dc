"""What every solver reports after each converged step, and to whom.

All analyses (static Newton, arc length, the PETSc arc-length driver, both integrators)
call one observer with one record per converged step; the observer returns True to stop
the analysis after that step (a stop criterion reached, an interrupt, a step limit).
The solvers know nothing of what the observer does with it (io/observers.py writes the
history, fields and checkpoints and prints progress)."""
from dataclasses import dataclass
from typing import Any, Protocol

__all__ = ["AnalysisFailure", "LANDING_TOLERANCE", "Observer", "StepRecord", "reason_name_of"]

# a stop value counts as landed on within this fraction of it (of 1 for values below 1): the
# arc length's last increment ends there (solvers/arclength.StopTarget), the observer's stop
# criterion accepts twice it (io/observers.StopCriterion)
LANDING_TOLERANCE = 1e-9


@dataclass(frozen=True)
class StepRecord:
    step: int                 # 1, 2, ... (a continued run goes on counting)
    time: float               # history.csv's time column: load factor (static), arc length
                              # (arc length), t (dynamics)
    load_factor: float        # static / arc length: λ; dynamics: the first load group's φ(t)
    iterations: int           # Newton iterations of this step
    state: Any                # the converged coordinates (PETSc Vec, owned part)
    dynamics: Any = None      # the integrator (velocities, multipliers, energies), dynamics only
    next_dt: float = 0.0      # the step size the integrator tries next (checkpoints)
    solver: Any = None        # the solver object (its convergence history), statics


class Observer(Protocol):
    def __call__(self, record: StepRecord) -> bool:
        """Called with the start (step 0: the state before the first step, no iterations; a
        continued run does not repeat it) and after each converged step; True stops the
        analysis after a step (the start cannot stop it)."""


def reason_name_of(reasons: Any, code: int) -> str:
    """The name of a PETSc converged-reason code (reasons: e.g. PETSc.SNES.ConvergedReason),
    for the records and messages of a step."""
    for name, value in vars(reasons).items():
        if value == code and not name.startswith("_"):
            return str(name)
    return str(code)


class AnalysisFailure(RuntimeError):
    """An analysis that could not go on: a step not converged after its cut-backs, a path
    that turns back with analysis.retrace = "stop".  Each solver's failure class derives
    from it, and the runner catches this one class (exit 3; run.json keeps the steps
    before): a new solver registers its failure by deriving from it."""
