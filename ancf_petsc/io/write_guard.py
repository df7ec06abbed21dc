"""Writing results when the disk fills or the file system fails (docs/guide/promises.md).

- `OutputError`: results could not be written (a full disk, a file-size limit, an I/O
  error).  The run stops (exit 3), run.json says which file and why, and everything
  written before stays as it was (every file is replaced by a rename, never rewritten in
  place; io/output.py).
- `Reserve`: OUT/.ancf-petsc.reserve, RESERVE_BYTES written when the run takes its folder
  and removed before the run records a failure, so that run.json and error.log fit on a
  disk that filled meanwhile; removed at every end, and as a stale file at the next start.
- `CapturedStderr`: the C libraries (HDF5's error stack, PETSc's error traceback) print to
  file descriptor 2 when a write fails, 63-134 lines on the terminal; around our HDF5
  writes that descriptor goes to a per-rank file, which becomes error.log after a failure
  (and is removed, empty, after a good run).
"""
import contextlib
import ctypes
import errno
import os
import shutil
import sys
from typing import Any, Callable, Iterator, Optional, Union
from pathlib import Path

__all__ = ["CapturedStderr", "describe", "OutputError", "raise_if_any", "RESERVE", "Reserve",
           "RESERVE_BYTES", "silence_hdf5_error_stack"]

RESERVE = ".ancf-petsc.reserve"
RESERVE_BYTES = 256 * 1024          # run.json (a few KiB), error.log with a dump (~10 KiB), the renames' temporaries


class OutputError(RuntimeError):
    """Results could not be written (exit 3; run.json says which file and why)."""


def raise_if_any(comm: Any, failure: Optional[str], on_failure: Optional[Callable[[], None]] = None) -> None:
    """OutputError on every rank when a write failed on any (collective: a rank's `failure`
    is its message or None); on_failure() runs first on every rank (its cleanup)."""
    failures = comm.tompi4py().allgather(failure) if comm.getSize() > 1 else [failure]
    first = next((f for f in failures if f), None)
    if first:
        if on_failure is not None:
            on_failure()
        raise OutputError(first)


def describe(out_dir: Union[str, Path], err: BaseException, what: str) -> str:
    """One line for a failed write of `what` into out_dir: the disk full (with what is
    free), a file-size limit, or the system's words."""
    try:
        free = shutil.disk_usage(out_dir).free
    except OSError:
        free = None
    code = getattr(err, "errno", None)
    if code in (errno.ENOSPC, errno.EDQUOT) or (free is not None and free < RESERVE_BYTES):
        cause = f"the file system holding {out_dir} is full ({free // 1024 if free is not None else '?'} KiB free)"
    elif code == errno.EFBIG or (code is None and _file_size_limit() is not None):
        # (an error of PETSc's HDF5 viewer carries no errno: a finite limit is the likely cause)
        cause = f"a file would exceed the file-size limit (ulimit -f: {_file_size_limit()} bytes)"
    elif isinstance(err, OSError) and err.strerror:
        cause = err.strerror
    else:
        cause = f"an I/O error ({type(err).__name__}: {str(err).splitlines()[0] if str(err) else ''})"
    return f"cannot write {what}: {cause}"


def _file_size_limit():
    """The process' file-size limit in bytes (RLIMIT_FSIZE), None when unlimited."""
    import resource
    soft, _ = resource.getrlimit(resource.RLIMIT_FSIZE)
    return None if soft == resource.RLIM_INFINITY else soft


class Reserve:
    """Space kept back for the run's own record (rank 0)."""

    def __init__(self, out_dir: Union[str, Path]) -> None:
        self.path = Path(out_dir) / RESERVE

    def keep(self) -> None:
        try:
            with open(self.path, "wb") as f:
                f.write(b"\0" * RESERVE_BYTES)
        except OSError:                  # a disk full from the start: the first write says so
            self.path.unlink(missing_ok=True)

    def release(self) -> None:
        self.path.unlink(missing_ok=True)


class CapturedStderr:
    """File descriptor 2 of this rank redirected to OUT/.ancf-petsc.stderr.<rank> inside
    `with self:` blocks (the HDF5 writes)."""

    def __init__(self, out_dir: Union[str, Path], rank: int) -> None:
        self.path = Path(out_dir) / f".ancf-petsc.stderr.{rank}"
        self._fd = None

    def _open(self):
        if self._fd is None:
            try:
                self._fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
            except OSError:
                self._fd = -1
        return self._fd

    @contextlib.contextmanager
    def __call__(self) -> Iterator[None]:
        fd = self._open()
        if fd < 0:
            yield
            return
        sys.stderr.flush()
        saved = os.dup(2)
        os.dup2(fd, 2)
        try:
            yield
        finally:
            sys.stderr.flush()           # Python's own words of the block (an ignored exception)
            os.dup2(saved, 2)
            os.close(saved)

    def text(self) -> str:
        try:
            return self.path.read_text(errors="replace")
        except OSError:
            return ""

    def close(self, keep: bool = False) -> None:
        """Close; remove the file unless keep (or unless it holds something)."""
        if self._fd is not None and self._fd >= 0:
            os.close(self._fd)
        self._fd = None
        if not keep and not self.text():
            self.path.unlink(missing_ok=True)


def silence_hdf5_error_stack() -> None:
    """Turn off HDF5's automatic printing of its error stack (H5Eset_auto2(H5E_DEFAULT,
    NULL, NULL)) in the HDF5 library PETSc loaded: a failed write is then PETSc's error,
    reported by us in one line, not 30 lines of HDF5-DIAG at the failure and again when
    PETSc closes its files at exit.  h5py's own HDF5 is another library, silent already."""
    try:
        with open("/proc/self/maps") as f:
            paths = {line.split()[-1] for line in f if "libhdf5" in line and "h5py" not in line}
    except OSError:
        return
    for path in paths:
        try:
            lib = ctypes.CDLL(path)
            lib.H5Eset_auto2.argtypes = (ctypes.c_int64, ctypes.c_void_p, ctypes.c_void_p)
            lib.H5Eset_auto2(0, None, None)          # H5E_DEFAULT is (hid_t) 0
        except (OSError, AttributeError):
            pass
