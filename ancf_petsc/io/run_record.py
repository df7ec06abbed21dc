"""run.json and error.log: what a run says about itself, on every exit path (README, "What
we promise").  A run's outcome is recorded explicitly; nothing defaults to success."""
import traceback
from pathlib import Path

from petsc4py import PETSc

from .output import write_run_json

# exit statuses of `ancf-petsc run`; run.json records the same
EXIT_OK, EXIT_INPUT, EXIT_STEP, EXIT_INTERNAL = 0, 2, 3, 4


class RunFailed(RuntimeError):
    """The analysis did not reach its end; results of finished steps are kept (exit 3)."""


class InternalError(RuntimeError):
    """An unexpected error (a bug, a PETSc error): run.json says so, the traceback is in
    `log` (exit 4)."""

    def __init__(self, message, log):
        super().__init__(message)
        self.log = log


def record_internal_error(out_dir, err, comm, info=None):
    """Write the traceback of `err` to OUT/error.log (rank r > 0: error.rank<r>.log) and,
    on rank 0, a run.json that says the run failed and why; returns the InternalError to
    raise."""
    rank = comm.getRank()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    log = out_dir / ("error.log" if rank == 0 else f"error.rank{rank}.log")
    log.write_text("".join(traceback.format_exception(err)))
    message = f"{type(err).__name__}: {err}".splitlines()[0] if str(err) else type(err).__name__
    if rank == 0:
        write_run_json(out_dir, {**(info or {}), "converged": False, "finished": False,
                                 "exit_status": EXIT_INTERNAL, "reason": f"internal error: {message}",
                                 "error_log": str(log)})
    return InternalError(message, log)


def timings(wall, setup, stages):
    """run.json's timings_s from our PETSc log stages: rank 0's own share (the ranks are
    balanced by construction); the factorisation (PCSetUp) is logged beside, not inside,
    KSPSolve."""
    def event(name):
        e = PETSc.Log.Event(name)
        return sum(e.getPerfInfo(stage=s.id)["time"] for s in stages)
    t_asm, t_lin, t_out = event("ANCFAssembly"), event("KSPSolve") + event("PCSetUp"), event("ANCFOutput")
    return {"setup": setup, "assembly": t_asm, "linear_solve": t_lin, "output": t_out,
            "other": max(wall - setup - t_asm - t_lin - t_out, 0.0)}
