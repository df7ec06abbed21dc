"""Boundary checkpoints of a sequence of analyses: what `--restart` of a sequence continues from.

After each analysis of a sequence that finished, the runner stores what the next analysis
starts from (sequence_runner.Carry: the coordinates, the reference geometry they are on, the
velocities, the committed plastic history and plastic work of each element block) in
`TOP/boundary-checkpoints/` (a name no analysis can take: analysis names have no "-"):

- `after_<k>.h5`: those arrays as global vectors in the rank-independent global order
  (io/restart.write_vectors, as the dynamic checkpoints), so a sequence stopped on 2 ranks
  continues on 1 or 3;
- `state.json`: the newest boundary: the index and name of the analysis it ends, its file
  and that file's SHA-256, the carried factors of the loads that started up to there
  (io/sequence.AnalysisSequence.factors, in the order of the scene's loads) and the scene
  fingerprint of each finished analysis (io/restart.scene_fingerprint): what a restart must
  keep for them to count as done.

Written as the restart checkpoints are (a temporary renamed into place, then state.json
replaced by a rename; the boundary before removed, by a name this module makes, never one
read from a file); read with the same distrust: state.json's file must be a bare
`after_<k>.h5` in the folder, its digest is checked before it is opened.
"""
import json
import os
import re
from pathlib import Path
from typing import Any, Callable, Optional, Union

from petsc4py import PETSc

from .restart import Checkpoint, RestartError, file_digest, fingerprint_digest, write_temporary
from .write_guard import describe, raise_if_any

__all__ = ["BOUNDARY_NAME", "Boundary", "FOLDER", "FORMAT", "clear", "load", "save"]

FOLDER = "boundary-checkpoints"
FORMAT = 1
BOUNDARY_NAME = re.compile(r"after_[0-9]{1,6}\.h5")     # fullmatch only
STATE = "state.json"


class Boundary:
    """The newest boundary of a sequence's results folder: `after` (the index of the analysis
    it ends), `name`, `factors`, `fingerprints` (one per finished analysis) and `checkpoint`
    (io/restart.Checkpoint: read(name, local_size))."""

    def __init__(self, entry: dict[str, Any], checkpoint: Checkpoint) -> None:
        self.after: int = entry["after"]
        self.name: str = entry["name"]
        self.factors: list[Optional[float]] = entry["factors"]
        self.fingerprints: list[dict[str, Any]] = entry["fingerprints"]
        self.checkpoint = checkpoint

    def close(self) -> None:
        self.checkpoint.close()


def _folder(top: Union[str, Path]) -> Path:
    return Path(top) / FOLDER


def clear(top: Union[str, Path], comm: Any) -> None:
    """A fresh run of a sequence: the boundaries of an earlier run removed (files of the
    names this module writes only; their temporaries went when the run took the folder,
    io/lock.STALE_TEMPORARIES)."""
    d = _folder(top)
    if comm.getRank() == 0 and d.is_dir() and not d.is_symlink():
        for f in d.iterdir():
            if f.is_file() and (BOUNDARY_NAME.fullmatch(f.name) or f.name == STATE):
                f.unlink(missing_ok=True)
    comm.barrier()


def save(top: Union[str, Path], comm: Any, after: int, name: str, chunks: dict[str, Any],
         factors: list[Optional[float]], fingerprints: list[dict[str, Any]],
         capture: Callable[..., Any]) -> None:
    """Store the boundary after analysis `after` (chunks: this rank's part of each global
    array, a replicated one whole on rank 0); OutputError on every rank if the write fails,
    the boundary before left as it was."""
    d = _folder(top)
    file = f"after_{after}.h5"
    if comm.getRank() == 0:
        d.mkdir(parents=True, exist_ok=True)
    comm.barrier()
    write_temporary(d / (file + ".tmp"), comm, chunks, after, top, f"the boundary checkpoint {file}", capture)
    entry = {"format": FORMAT, "after": after, "name": name, "file": file, "factors": factors,
             "fingerprints": fingerprints, "scene_sha256": [fingerprint_digest(f) for f in fingerprints],
             "ranks": comm.getSize()}
    raise_if_any(comm, _publish(d, file, entry, top) if comm.getRank() == 0 else None)


def _publish(d: Path, file: str, entry: dict[str, Any], top: Union[str, Path]) -> Optional[str]:
    """Rank 0: the written file renamed into place, state.json replaced, the boundary
    before removed; the failure's message, or None."""
    tmp = d / (file + ".tmp")
    try:
        os.replace(tmp, d / file)
        t = d / (STATE + ".tmp")
        t.write_text(json.dumps({**entry, "sha256": file_digest(d / file)}, default=str))
        os.replace(t, d / STATE)
        for old in d.iterdir():
            if BOUNDARY_NAME.fullmatch(old.name) and old.name != file:
                old.unlink(missing_ok=True)
    except OSError as err:
        for t in (tmp, d / (STATE + ".tmp")):
            t.unlink(missing_ok=True)
        return describe(top, err, f"the boundary checkpoint {file}")
    return None


def _checked(entry: Any, where: Path) -> dict[str, Any]:
    """state.json as save() writes it, or RestartError naming what is wrong."""
    if not isinstance(entry, dict) or entry.get("format") != FORMAT:
        raise RestartError(f"{where}: not a boundary checkpoint of this version (a table with format = {FORMAT})")
    types = {"after": int, "name": str, "file": str, "sha256": str, "factors": list, "fingerprints": list}
    for key, kind in types.items():
        if not isinstance(entry.get(key), kind) or isinstance(entry.get(key), bool):
            raise RestartError(f"{where}: {key} is missing or not a {kind.__name__} (got {entry.get(key)!r})")
    if not BOUNDARY_NAME.fullmatch(entry["file"]) or entry["file"] != f"after_{entry['after']}.h5":
        raise RestartError(f"{where}: file = {entry['file']!r} is not this folder's boundary checkpoint (a bare "
                           "name after_<k>.h5): refused, nothing read or deleted")
    if not re.fullmatch(r"[0-9a-f]{64}", entry["sha256"]):
        raise RestartError(f"{where}: sha256 is not a SHA-256 digest")
    if entry["after"] < 0 or len(entry["fingerprints"]) != entry["after"] + 1 \
            or not all(isinstance(f, dict) for f in entry["fingerprints"]):
        raise RestartError(f"{where}: after and fingerprints do not fit (one scene per finished analysis)")
    if not all(f is None or (isinstance(f, (int, float)) and not isinstance(f, bool)) for f in entry["factors"]):
        raise RestartError(f"{where}: factors must be numbers (or null)")
    return entry


def load(top: Union[str, Path], comm: Any) -> Optional[Boundary]:
    """The newest boundary of a sequence's results folder, or None where none was written
    (no analysis finished); RestartError where one is listed and cannot be trusted."""
    d = _folder(top)
    where = d / STATE
    if not where.exists():
        return None
    try:
        entry = _checked(json.loads(where.read_text()), where)
    except (OSError, ValueError) as err:
        raise RestartError(f"--restart {top}: unreadable {where} ({err})") from None
    except RestartError as err:
        raise RestartError(f"--restart {top}: {err}") from None
    path = d / entry["file"]
    bad = None
    if comm.getRank() == 0:
        if path.is_symlink() or not path.is_file():
            bad = f"{path} is missing" if not path.exists() else f"{path} is not a plain file"
        elif file_digest(path) != entry["sha256"]:
            bad = f"{path} is damaged (its SHA-256 is not the one recorded when it was written)"
    bad = comm.tompi4py().bcast(bad, root=0)
    if bad:
        raise RestartError(f"--restart {top}: the boundary after the analysis {entry['name']!r}: {bad}; rerun "
                           "the sequence from the start")
    cp = Checkpoint(path, {"step": entry["after"]}, comm)
    try:
        complete = cp.read("complete", None)
        if complete.size != 1 or int(complete[0]) != entry["after"]:
            raise RestartError(f"--restart {top}: {path} is incomplete")
    except (RestartError, PETSc.Error):
        cp.close()
        raise
    return Boundary(entry, cp)
