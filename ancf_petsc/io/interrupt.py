"""Stop a run at a step boundary on SIGINT (Ctrl-C) or SIGTERM (mpirun's and batch
schedulers' way of stopping a job).

A signal only sets a flag; the runner asks `requested(comm)` after each finished step has
written its history row, fields and checkpoint.  So an output step is never cut between
fields.h5 and fields.xdmf, and all MPI ranks stop after the same step (one small
allreduce per step decides, since a signal reaches the ranks at different moments).  A
second signal, for a step that takes too long, interrupts at once (KeyboardInterrupt).
"""
import signal
import threading

from mpi4py import MPI

SIGNALS = (signal.SIGINT, signal.SIGTERM)


class StepBoundaryInterrupt:
    def __init__(self):
        self.signal_name = None
        self._previous = {}

    def install(self):
        # handlers can only be installed from the main thread (an embedding app may run us elsewhere)
        if threading.current_thread() is threading.main_thread():
            for s in SIGNALS:
                self._previous[s] = signal.signal(s, self._handler)
        return self

    def restore(self):
        for s, h in self._previous.items():
            signal.signal(s, h)
        self._previous.clear()

    def _handler(self, signum, frame):
        if self.signal_name is not None:
            raise KeyboardInterrupt
        self.signal_name = signal.Signals(signum).name

    def requested(self, comm):
        """True on every rank when any rank has received a signal (collective)."""
        return bool(comm.tompi4py().allreduce(int(self.signal_name is not None), op=MPI.MAX))
