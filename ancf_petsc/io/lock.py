"""One run per results folder: OUT/.ancf-petsc.lock (docs/guide/promises.md).

A run (fresh or `--restart`) takes the folder before it writes anything into it: rank 0
creates the lock file exclusively (O_CREAT | O_EXCL, atomic on a local file system) with
the holder's host, pid, the process' start time and the command.  A second run into the
folder while the first holds it is refused at once (bad input, exit 2) with the holder
named.  A lock left by a process that is gone (a hard kill) is recognised as stale when
its host is this machine and its pid is not running, or runs a process started at
another moment (a reused pid); it is then replaced.  A lock from another host is never
taken over: the message says how to remove it.

Taking the folder also removes what an interrupted run of ours can leave behind: the
`.tmp` files of the atomic replacements (run.json, history.csv, fields.xdmf,
restart/state.json, checkpoints being written, an eigen analysis' tables, a sequence's boundary
checkpoints).
"""
import json
import os
import socket
import time
from pathlib import Path
from typing import Any, Callable, Union

__all__ = ["FolderInUse", "LOCK", "ResultsLock", "STALE_TEMPORARIES", "holder_is_gone"]

LOCK = ".ancf-petsc.lock"
# the temporaries of our own atomic writes (write, then rename): never a user's file
# (and Open MPI's lock files of our HDF5 files, left by a run that ended without MPI_Finalize:
# io/run_record.OutputStopped)
STALE_TEMPORARIES = ("run.json.tmp", "run.json.signal.tmp", "history.csv.tmp", "fields.xdmf.tmp",
                     "restart/state.json.tmp", "restart/scene.json.tmp", "restart/checkpoint_*.h5.tmp",
                     "modes.csv.tmp", "buckling.csv.tmp", "modes.h5.tmp",
                     "boundary-checkpoints/state.json.tmp", "boundary-checkpoints/after_*.h5.tmp",
                     "boundary-checkpoints/after_*.h5*.lock",
                     ".ancf-petsc.reserve", ".ancf-petsc.stderr.*",
                     ".fields.shadow.h5-*.lock", "fields.h5-*.lock", "restart/checkpoint_*.h5*.lock")


class FolderInUse(RuntimeError):
    """The results folder is held by another run (bad input: exit 2)."""


def _start_time(pid):
    """The start time of a process in clock ticks since boot (/proc/PID/stat field 22), or
    None where /proc does not tell."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
        return int(stat.rsplit(")", 1)[1].split()[19])
    except (OSError, ValueError, IndexError):
        return None


def _alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def holder_is_gone(holder: dict[str, Any]) -> bool:
    """Whether the lock's holder (its recorded dict) is certainly not running."""
    if holder.get("host") != socket.gethostname():
        return False
    pid = holder.get("pid")
    if not isinstance(pid, int) or pid <= 0:
        return True
    if not _alive(pid):
        return True
    started = holder.get("started_ticks")
    return started is not None and _start_time(pid) not in (None, started)


class ResultsLock:
    """The lock of one results folder, held by rank 0 of a run (the ranks share it)."""

    def __init__(self, out_dir: Union[str, Path], comm: Any, command: str = "",
                 log: Callable[..., None] = print) -> None:
        self.dir = Path(out_dir)
        self.path = self.dir / LOCK
        self.comm, self.command, self.log = comm, command, log
        self.held = False
        self.created_dir = False

    def _holder(self):
        try:
            return json.loads(self.path.read_text())
        except (OSError, ValueError):
            return {}

    def _try_create(self):
        record = {"host": socket.gethostname(), "pid": os.getpid(), "started_ticks": _start_time(os.getpid()),
                  "since": time.strftime("%Y-%m-%d %H:%M:%S"), "command": self.command}
        try:
            fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        except FileExistsError:
            return False
        with os.fdopen(fd, "w") as f:
            f.write(json.dumps(record))
        return True

    def _acquire_on_root(self):
        """None when taken, else the refusal's message."""
        if self.dir.exists() and not self.dir.is_dir():
            return f"{self.dir}: the results folder is a file, not a folder"
        if not self.dir.exists():
            try:
                self.dir.mkdir(parents=True)
            except FileExistsError:
                pass
            except OSError as err:
                return f"{self.dir}: cannot create the results folder ({err.strerror})"
            else:
                self.created_dir = True
        for _ in range(3):
            try:
                if self._try_create():
                    return None
            except OSError as err:
                return f"{self.dir}: cannot write in the results folder ({err.strerror})"
            holder = self._holder()
            if holder and not holder_is_gone(holder):
                return (f"{self.dir} is in use by another run (pid {holder.get('pid')} on {holder.get('host')} since "
                        f"{holder.get('since')}: {holder.get('command') or '?'}); choose another --out, or, if "
                        f"that run is gone, remove {self.path}")
            # stale (or unreadable: a holder killed while writing it); replace it
            try:
                self.path.unlink()
            except FileNotFoundError:
                pass
            except OSError as err:
                return f"{self.path}: a stale lock that cannot be removed ({err.strerror})"
            self.log(f"ancf-petsc: removed the stale lock of pid {holder.get('pid')} in {self.dir}")
        return f"{self.dir}: the lock could not be taken (another run is starting there)"

    def acquire(self) -> "ResultsLock":
        """Take the folder (collective); FolderInUse when another run holds it."""
        refusal = None
        if self.comm.getRank() == 0:
            refusal = self._acquire_on_root()
        refusal = self.comm.tompi4py().bcast(refusal, root=0)
        if refusal is not None:
            raise FolderInUse(refusal)
        self.held = True
        if self.comm.getRank() == 0:
            self._clean_temporaries()
        return self

    def _clean_temporaries(self):
        for pattern in STALE_TEMPORARIES:
            for p in self.dir.glob(pattern):
                if p.is_file() or p.is_symlink():
                    p.unlink(missing_ok=True)

    def release(self, remove_empty_dir: bool = False) -> None:
        """Give the folder back (rank 0 alone, after everything of its own is written: not
        collective, so that it also runs after an error on one rank); remove_empty_dir: a
        refused run also removes the folder it created, when nothing else is in it."""
        if not self.held:
            return
        self.held = False
        if self.comm.getRank() == 0:
            if self._holder().get("pid") == os.getpid():
                self.path.unlink(missing_ok=True)
            if remove_empty_dir and self.created_dir:
                try:
                    self.dir.rmdir()
                except OSError:
                    pass
