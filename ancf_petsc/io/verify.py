"""`ancf-petsc verify RESULT_DIR`: whether a results folder is whole (docs/guide/promises.md).

Serial and read-only (h5py, no PETSc).  It checks what a run records about its own files:

- run.json parses and says how the run ended;
- history.csv: a header and whole rows of numbers, steps counting up;
- fields.h5 opens, holds every field step fields.xdmf lists, and each step's checksum
  (io/output.field_checksum_share, recorded in fields.xdmf) matches;
- restart/state.json lists checkpoints by bare names, and each checkpoint file's SHA-256
  is the one recorded when it was written;
- a lock (io/lock.py) held by a running process is reported (the folder is being written).

Exit status: 0 whole, 1 damaged (each problem one line), 2 not a results folder.
"""
import csv
import json
from pathlib import Path
from typing import Union

from .lock import LOCK, holder_is_gone
from .output import field_problems

__all__ = ["NotAResultsFolder", "verify"]


class NotAResultsFolder(ValueError):
    pass


def _history(path: Path) -> tuple[list[str], int]:
    problems = []
    with open(path, newline="", errors="replace") as f:
        rows = list(csv.reader(f))
    if not rows or rows[0][:4] != ["step", "time", "load_factor", "iterations"]:
        return [f"{path}: no history header"], 0
    previous = -1
    for line, r in enumerate(rows[1:], start=2):
        try:
            step = int(r[0])
            values = [float(v) for v in r[1:]]
        except (ValueError, IndexError):
            problems.append(f"{path}: line {line} is not a row of numbers")
            break
        if len(values) + 1 != len(rows[0]) or step <= previous:
            problems.append(f"{path}: line {line} is not a whole row after step {previous}")
            break
        previous = step
    return problems, len(rows) - 1


def _fields(d: Path) -> tuple[list[str], str]:
    xdmf, h5 = d / "fields.xdmf", d / "fields.h5"
    if not xdmf.exists() and not h5.exists():
        return [], "no fields"
    if not xdmf.exists():
        return [f"{xdmf} is missing"], ""
    listed = (xdmf.read_text(errors="replace")).count("<Time ")
    problems, checked = field_problems(d, listed, "fields.xdmf")
    if problems and not checked:         # missing, unreadable, too few steps: nothing was compared
        return problems, ""
    note = f"{listed} field steps" + ("" if checked == listed else f" ({listed - checked} without a checksum)")
    return problems, note


def _checkpoints(d: Path) -> tuple[list[str], str]:
    from .restart import RestartError, checked_state, file_digest
    state_file = d / "restart" / "state.json"
    if not state_file.exists():
        return [], "no checkpoints"
    try:
        state = checked_state(json.loads(state_file.read_text()), d / "restart")
    except (OSError, ValueError, RestartError) as err:
        return [f"{state_file}: {err}"], ""
    problems = []
    for e in state["checkpoints"]:
        path = d / "restart" / e["file"]
        if path.is_symlink() or not path.is_file():
            problems.append(f"{path} (step {e['step']}) is missing")
        elif "sha256" in e and file_digest(path) != e["sha256"]:
            problems.append(f"{path} (step {e['step']}) is damaged (its SHA-256 is not the one recorded)")
    return problems, f"{len(state['checkpoints'])} checkpoint(s), newest of step " \
                      f"{state['checkpoints'][0]['step'] if state['checkpoints'] else '-'}"


def verify(result_dir: Union[str, Path]) -> tuple[list[str], list[str]]:
    """(problems, notes) of a results folder; NotAResultsFolder when it is none."""
    d = Path(result_dir)
    if not d.is_dir() or not any((d / f).exists() for f in ("run.json", "history.csv", "fields.h5")):
        raise NotAResultsFolder(f"{d}: not a results folder (no run.json, history.csv or fields.h5)")
    problems, notes = [], []
    lock = d / LOCK
    if lock.exists():
        try:
            holder = json.loads(lock.read_text())
        except (OSError, ValueError):
            holder = {}
        if holder and not holder_is_gone(holder):
            notes.append(f"in use by pid {holder.get('pid')} on {holder.get('host')} since {holder.get('since')}: "
                         "the files are being written")
    try:
        info = json.loads((d / "run.json").read_text())
        notes.append(f"run.json: exit status {info.get('exit_status')}, {info.get('reason')}")
    except FileNotFoundError:
        problems.append(f"{d / 'run.json'} is missing (a run that was killed, or is still running)")
    except (OSError, ValueError) as err:
        problems.append(f"{d / 'run.json'} cannot be read ({err})")
    if (d / "history.csv").exists():
        p, rows = _history(d / "history.csv")
        problems += p
        notes.append(f"history.csv: {rows} rows")
    else:
        problems.append(f"{d / 'history.csv'} is missing")
    for part in (_fields, _checkpoints):
        p, note = part(d)
        problems += p
        if note:
            notes.append(note)
    return problems, notes
