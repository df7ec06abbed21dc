"""run.json and error.log: what a run says about itself, on every exit path (docs/guide/promises.md).  A run's outcome is recorded explicitly; nothing defaults to success."""
import contextlib
import resource
import time
import traceback
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Literal, Optional, Sequence, Union

from petsc4py import PETSc

from .output import write_run_json
from .write_guard import OutputError, Reserve

__all__ = ["EXIT_INPUT", "EXIT_INTERNAL", "EXIT_OK", "EXIT_STEP", "InternalError", "Outcome",
           "OutputStopped", "ResultInDoubt", "RunFailed", "RunRecord", "record_internal_error", "timings"]

# exit statuses of `ancf-petsc run`; run.json records the same
EXIT_OK, EXIT_INPUT, EXIT_STEP, EXIT_INTERNAL = 0, 2, 3, 4


class RunFailed(RuntimeError):
    """The analysis did not reach its end; results of finished steps are kept (exit 3)."""


class ResultInDoubt(RunFailed):
    """RunFailed of a run that converged every step and reached its end, but whose result it
    has reason to doubt (an arc-length path that turned too much within an increment: exit 3)."""


class OutputStopped(RunFailed):
    """RunFailed of a run whose results could not be written (io/write_guard.OutputError).
    Its record is complete; the HDF5 library may still hold the file whose write failed,
    and closing it at MPI_Finalize crashed HDF5 1.10 (a SIGSEGV in H5F__close_cb after a
    file-size limit's EFBIG): the command line ends such a process without finalising."""


class InternalError(RuntimeError):
    """An unexpected error (a bug, a PETSc error): run.json says so, the traceback is in
    `log` (exit 4)."""

    def __init__(self, message: str, log: Union[str, Path]) -> None:
        super().__init__(message)
        self.log = log


@dataclass(frozen=True)
class Outcome:
    converged: bool
    finished: bool
    exit_status: int
    reason: str


def record_internal_error(out_dir: Union[str, Path], err: BaseException, comm: Any,
                          info: Optional[dict[str, Any]] = None) -> "InternalError":
    """Write the traceback of `err` to OUT/error.log (rank r > 0: error.rank<r>.log) and,
    on rank 0, a run.json that says the run failed and why; returns the InternalError to
    raise."""
    rank = comm.getRank()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    log = out_dir / ("error.log" if rank == 0 else f"error.rank{rank}.log")
    text = "".join(traceback.format_exception(err))
    try:
        log.write_text(text)
    except OSError:                   # a full disk: the space kept back for the record
        Reserve(out_dir).release()
        try:
            log.write_text(text)
        except OSError:
            pass
    message = f"{type(err).__name__}: {err}".splitlines()[0] if str(err) else type(err).__name__
    if rank == 0:
        write_run_json(out_dir, {**(info or {}), "converged": False, "finished": False,
                                 "exit_status": EXIT_INTERNAL, "reason": f"internal error: {message}",
                                 "error_log": str(log)})
    return InternalError(message, log)


def _peak_memory_mb(comm: PETSc.Comm, together: bool) -> list[float]:
    """Each rank's peak resident memory (getrusage's ru_maxrss, MB), gathered where every rank
    is here (else this rank's alone)."""
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0       # (Linux: kB)
    peaks = comm.tompi4py().allgather(peak) if together and comm.getSize() > 1 else [peak]
    return [round(float(p), 1) for p in peaks]


def timings(wall: float, setup: float, stages: Sequence[Any]) -> dict[str, float]:
    """run.json's timings_s from our PETSc log stages: rank 0's own share (the ranks are
    balanced by construction); the factorisation (PCSetUp) is logged beside, not inside,
    KSPSolve."""
    def event(name: str) -> float:
        e = PETSc.Log.Event(name)
        return sum(e.getPerfInfo(stage=s.id)["time"] for s in stages)
    t_asm, t_lin, t_out = event("ANCFAssembly"), event("KSPSolve") + event("PCSetUp"), event("ANCFOutput")
    return {"setup": setup, "assembly": t_asm, "linear_solve": t_lin, "output": t_out,
            "other": max(wall - setup - t_asm - t_lin - t_out, 0.0)}


class RunRecord:
    """The outcome of one run's solve, written to run.json whatever happens (a context
    manager around the solve).

    stages: the setup and solve PETSc log stages (the solve stage is pushed for the block);
    interrupt: the run's StepBoundaryInterrupt, restored on leaving; input_errors / step_failures: the exception types that are bad input (exit 2: found
    once solving began, e.g. a checkpoint's joints) and unconverged steps (exit 3).  Inside
    the block the runner sets `outcome` on a normal end (`outcome_of`); leaving the block
    writes run.json (or, for an unexpected error, error.log and run.json) and raises
    RunFailed / InternalError / the input error as the exit status asks."""

    def __init__(self, out_dir: Path, info: dict[str, Any], output: Any, observer: Any, interrupt: Any,
                 stages: Sequence[Any], t_start: float, t_setup: float, input_errors: tuple[type[BaseException], ...],
                 step_failures: tuple[type[BaseException], ...], resume: Any = None,
                 work: Any = None, path: Any = None) -> None:
        self.out_dir, self.info, self.output, self.observer = out_dir, info, output, observer
        self.interrupt, self.stages, self.t_start, self.t_setup = interrupt, stages, t_start, t_setup
        self.input_errors, self.step_failures, self.resume = input_errors, step_failures, resume
        self.work = work               # solvers/reuse.Work of the solve (run.json "work"), or None
        self.path = path               # solvers/arclength.PathHealth (run.json "path"), or None
        self.outcome: Optional[Outcome] = None
        self._output_failure = False       # the outcome is a failed write (OutputStopped)

    def __enter__(self) -> "RunRecord":
        self.stages[1].push()                       # the solve stage
        self.interrupt.on_signal = self.signalled
        return self

    def signalled(self, signal_name: str) -> None:
        """At the first signal (from the signal handler, rank 0 writes): run.json says the
        run is stopping, so that a SIGKILL before the step in progress ends (mpirun's, a
        scheduler's) leaves a record of the interruption, never one of success or none."""
        if self.output.comm.getRank() == 0:
            reason = (f"interrupted in step {self.observer.steps + 1} ({signal_name}): stopping after it; if this "
                      "record remains, the run was killed before that step ended")
            with contextlib.suppress(OSError):         # inside a signal handler: never raise
                write_run_json(self.out_dir, {**self.info, "converged": False, "finished": False,
                                              "exit_status": EXIT_STEP, "reason": reason},
                               tmp_name="run.json.signal.tmp")

    def _output_failed(self, err):
        """The outcome of a run whose results could not be written (exit 3, one line)."""
        self._output_failure = True
        steps = self.observer.steps
        return Outcome(False, False, EXIT_STEP, f"{err} (after step {steps}; history.csv, fields.h5 and the "
                                                "checkpoints keep what was written before)")

    def interrupted(self, signal_name: str) -> str:
        return f"interrupted after step {self.observer.steps} ({signal_name})"

    def outcome_of(self, kind: Any, stopped: bool, criterion: Any, signal: Any, limit: Any) -> "Outcome":
        """The outcome of a solve that returned: a step limit, an interrupt, or the
        analysis' own end (kind.finished: its stop criterion, its last step)."""
        if limit is not None and limit.reached:
            return Outcome(True, False, EXIT_OK, f"stopped after {limit.limit} step(s) as asked "
                                                  f"(step_limit = {limit.limit})")
        if signal.requested:
            return Outcome(False, False, EXIT_STEP, self.interrupted(self.interrupt.signal_name))
        finished, reason = kind.finished(stopped, criterion)
        if self.interrupt.signal_name is not None:
            # a signal after the last step's check: the results are whole, but the run was
            # asked to stop (mpirun reports a failure): never a record of plain success
            return Outcome(finished, finished, EXIT_STEP, f"{reason}; interrupted ({self.interrupt.signal_name}) "
                                                          "as it ended")
        doubt = kind.doubt() if finished else None
        if doubt is not None:
            # every step converged and the end was reached, but the result is in doubt: no clean success
            return Outcome(True, True, EXIT_STEP, f"{reason}, but {doubt}")
        return Outcome(finished, finished, EXIT_OK if finished else EXIT_STEP, reason)

    def __exit__(self, kind: Optional[type[BaseException]], err: Optional[BaseException], tb: Any) -> Literal[False]:
        self.interrupt.closing = True         # a signal from here on is only noted
        unexpected = None
        if err is None:
            pass
        elif isinstance(err, OutputError):               # a full disk, an I/O error (io/write_guard.py)
            self.outcome = self._output_failed(err)
        elif isinstance(err, self.step_failures):
            self.outcome = Outcome(False, False, EXIT_STEP, str(err))
        elif isinstance(err, self.input_errors):
            self.outcome, unexpected = Outcome(False, False, EXIT_INPUT, str(err)), err
        elif isinstance(err, KeyboardInterrupt):         # a second Ctrl-C: at once
            self.outcome = Outcome(False, False, EXIT_STEP,
                                   self.interrupted(self.interrupt.signal_name or "SIGINT"))
        elif isinstance(err, Exception):
            unexpected = err
        # anything else (SystemExit ...) passes through with outcome None: recorded as aborted
        # the queued field steps go into fields.h5 within the solve's time, wherever every
        # rank gets here (publishing is collective: not after an unexpected error on
        # several ranks, which may have left the others elsewhere)
        together = ((err is None or isinstance(err, self.step_failures) or isinstance(err, self.input_errors)
                     or self.output.comm.getSize() == 1) and not isinstance(err, OutputError))
        if together:
            try:
                self.output.flush()
            except OutputError as flush_err:
                self.outcome, unexpected = self._output_failed(flush_err), None
            except Exception as flush_err:          # noqa: BLE001
                # fields.h5 lacks steps the run finished: an internal error (exit 4), unless
                # one is being recorded already
                if unexpected is None:
                    unexpected, self.outcome = flush_err, None
        self.stages[1].pop()
        wall = time.perf_counter() - self.t_start
        self.info.update({"options": PETSc.Options().getAll(), "steps": self.observer.steps,
                          "iterations": self.observer.iterations, "wall_time_s": wall,
                          "timings_s": timings(wall, self.t_setup, self.stages),
                          "peak_memory_mb": _peak_memory_mb(self.output.comm, together)})
        if self.work is not None:
            # every Newton iteration, residual and Jacobian evaluation and factorisation of
            # this process, failed attempts included ("iterations" counts converged steps')
            self.info["work"] = self.work.as_dict()
        if self.path is not None:
            self.info["path"] = self.path.as_dict()
        self.output.close()
        if self.output.write_failure and self.outcome is not None and self.outcome.exit_status == EXIT_OK:
            # history.csv's last row did not reach the disk (rank 0 closing it)
            self.outcome = self._output_failed(OutputError(self.output.write_failure))
        if self.resume is not None:
            self.resume.close()
        if self.outcome is None:        # an unexpected error, or a BaseException (SystemExit ...) passing through
            failure = record_internal_error(self.out_dir, unexpected or RuntimeError("the run was aborted"),
                                            self.output.comm, self.info)
            self.output.finish_record(failed=True)
            self.interrupt.restore()
            if unexpected is None:
                return False
            raise failure from unexpected
        self.output.run_json({**self.info, **asdict(self.outcome)})
        self.output.finish_record(failed=self.outcome.exit_status != EXIT_OK)
        self.interrupt.restore()
        if unexpected is not None:
            raise unexpected
        if self.outcome.exit_status != EXIT_OK:
            stopped = (OutputStopped if self._output_failure
                       else ResultInDoubt if self.outcome.converged and self.outcome.finished else RunFailed)
            raise stopped(self.outcome.reason) from err
        return False
