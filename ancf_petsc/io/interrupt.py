"""Stop a run at a step boundary on SIGINT (Ctrl-C) or SIGTERM (mpirun's and batch
schedulers' way of stopping a job).

A signal only sets a flag; the runner asks `requested(comm)` after each finished step has
written its history row, fields and checkpoint.  So an output step is never cut between
fields.h5 and fields.xdmf, and all MPI ranks stop after the same step (one small
allreduce per step decides, since a signal reaches the ranks at different moments).  A
second signal, for a step that takes too long, interrupts at once (KeyboardInterrupt).

Under Open MPI's mpirun the ranks never see the user's SIGINT or SIGTERM first (measured,
docs/guide/promises.md): mpirun answers either by ending the job, and sends the ranks
SIGCONT at once, SIGTERM later and SIGKILL after that — Open MPI 4 (ORTE) waits
odls_base_sigkill_timeout seconds (1 by default, 3 in scripts/env.sh) before each of the
two, Open MPI 5 (PRRTE) 0.25 s.  Ranks launched by Open MPI (OMPI_COMM_WORLD_SIZE set)
therefore take a SIGCONT that does not follow a job-control stop (SIGTSTP, Ctrl-Z) as the
first signal: they stop after the step in progress, whatever mpirun's timeout, and the
SIGTERM that follows is the second.  (A process stopped with the uncatchable SIGSTOP and
continued stops the run the same way.)

`on_signal(name)`, called at the first signal, lets the run record it at once (run.json
"interrupted ... stopping"): a SIGKILL before the step ends then leaves that record, never
an old one or none.
"""
import os
import signal
import threading
from typing import Any, Callable, Optional

from mpi4py import MPI

__all__ = ["JOB_CONTROL", "MPIRUN_ENDING", "SIGNALS", "StepBoundaryInterrupt", "launched_by_open_mpi"]

SIGNALS = (signal.SIGINT, signal.SIGTERM)
# mpirun's first word when it ends a job (see above); SIGTSTP: a job-control stop, after
# which a SIGCONT is only the job going on
JOB_CONTROL = (signal.SIGCONT, signal.SIGTSTP)
MPIRUN_ENDING = "SIGCONT from mpirun ending the job"


def launched_by_open_mpi() -> bool:
    return "OMPI_COMM_WORLD_SIZE" in os.environ


class StepBoundaryInterrupt:
    def __init__(self, on_signal: Optional[Callable[[str], None]] = None, watch_mpirun: Optional[bool] = None) -> None:
        self.signal_name = None
        self.on_signal = on_signal
        self.watch_mpirun = launched_by_open_mpi() if watch_mpirun is None else watch_mpirun
        self.closing = False             # the run is being recorded: only note a signal
        self.write_failed = False        # a rank could not write (requested(), io/write_guard.py)
        self._job_stopped = False
        self._previous: dict[int, Any] = {}

    def install(self) -> "StepBoundaryInterrupt":
        # handlers can only be installed from the main thread (an embedding app may run us elsewhere)
        if threading.current_thread() is threading.main_thread():
            for s in SIGNALS + (JOB_CONTROL if self.watch_mpirun else ()):
                self._previous[s] = signal.signal(s, self._handler)
        return self

    def restore(self) -> None:
        for s, h in self._previous.items():
            signal.signal(s, h)
        self._previous.clear()

    def _stop_for_job_control(self):
        """SIGTSTP: note it, then stop as its default action would (continued by SIGCONT)."""
        self._job_stopped = True
        signal.signal(signal.SIGTSTP, signal.SIG_DFL)
        os.kill(os.getpid(), signal.SIGTSTP)
        signal.signal(signal.SIGTSTP, self._handler)

    def _handler(self, signum, frame):
        if signum == signal.SIGTSTP:
            self._stop_for_job_control()
            return
        if signum == signal.SIGCONT:
            if self._job_stopped:        # fg after Ctrl-Z: the run goes on
                self._job_stopped = False
                return
            if self.signal_name is not None:
                return                   # mpirun may send it more than once: only SIGINT/SIGTERM are a second signal
            name = MPIRUN_ENDING
        else:
            name = signal.Signals(signum).name
        if self.signal_name is not None:
            if not self.closing:
                raise KeyboardInterrupt
            return
        self.signal_name = name
        if self.on_signal is not None and not self.closing:
            self.on_signal(name)

    def requested(self, comm: Any, write_failed: bool = False) -> bool:
        """True on every rank when any rank has received a signal (collective); with it,
        whether any rank could not write its results (write_failed, then self.write_failed)."""
        flags = comm.tompi4py().allreduce(int(self.signal_name is not None) | (2 if write_failed else 0), op=MPI.BOR)
        self.write_failed = bool(flags & 2)
        return bool(flags & 1)
