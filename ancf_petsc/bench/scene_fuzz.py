"""Mutation fuzzing of the scene reader (issue "Trust", item 3), shared by the test
(tests/test_scene_fuzz.py, a few hundred mutants) and the long sweep of the benchmark
(`scripts/bench fuzz`, bench/fuzz.md).

A mutant is a valid scene of runs/ with one change: a key dropped or misspelt, a value
of another type, NaN / ±inf / negative / zero / huge, an empty or repeated list, a list
one entry short or long.  Each mutant is written to a TOML file and run in-process for
its first step (`runner.run(..., step_limit=1)`).  What is allowed:

- exit 2 (SceneError, ModelError, RestartError, SolverOptionError): the message starts
  with the file's name and a key of the scene, and nothing was written;
- exit 0: the first step ran, run.json says so, history.csv has that step;
- exit 3 (RunFailed): the first step could not be converged (e.g. a load a thousand times
  the scene's), and run.json says so with converged = false.

Anything else (a traceback, exit 4, a results folder left behind by an input error) is a
failure.  Meshes are coarsened (at most 6 x 4 elements) before mutating, so that the
accepted mutants' first steps stay cheap; the reader sees the same keys.
"""
import copy
import json
import math
import re
from pathlib import Path
from typing import Any

import tomli_w

__all__ = ["RUNS", "KINDS", "TOP_KEYS", "TEXT_KINDS", "PETSC_OPTIONS", "PETSC_VALUES", "FOLDER_KINDS", "coarse",
           "base_scenes", "paths", "mutate", "describe", "run_mutant", "normalised", "mutate_text",
           "run_text_mutant", "mutate_petsc", "mutate_folder", "snapshot", "run_folder_mutant"]

RUNS = Path(__file__).resolve().parents[2] / "runs"
KINDS = ("drop", "misspell", "string", "number", "list", "table", "bool", "nan", "inf", "-inf", "negative",
         "zero", "huge", "empty", "repeat", "shorten", "lengthen")
TOP_KEYS = {"title", "body", "material", "fix", "prescribe", "load", "joint", "seam", "analysis", "petsc", "probe",
            "output"}

Raw = dict[str, Any]                 # a scene as read from TOML, before validation
KeyPath = tuple[Any, ...]            # keys and list indices from the top of a scene to a value


def coarse(raw: Raw) -> Raw:
    """The scene with every shell's divisions capped at 6 x 4."""
    raw = copy.deepcopy(raw)
    for b in raw.get("body", []):
        if "divisions" in b:
            b["divisions"] = [min(b["divisions"][0], 6), min(b["divisions"][1], 4)]
    return raw


def base_scenes() -> dict[str, Raw]:
    """{file name: coarsened raw dict} of the scenes in runs/ (a grid surface's point file
    made absolute: the mutants are written elsewhere)."""
    from ancf_petsc.io.scene import read_raw
    return {p.name: coarse(read_raw(p)) for p in sorted(RUNS.glob("*.toml"))}


def paths(node: Any, prefix: KeyPath = ()) -> list[KeyPath]:
    """Every key path (dict keys and list indices) below node."""
    out = []
    items = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else ()
    for k, v in items:
        out.append(prefix + (k,))
        out += paths(v, prefix + (k,))
    return out


def mutate(raw: Raw, path: KeyPath, kind: str) -> Raw | None:
    """A copy of raw with the value at path changed by `kind`; None when the kind does not
    apply to that value (the caller draws again)."""
    raw = copy.deepcopy(raw)
    parent = raw
    for p in path[:-1]:
        parent = parent[p]
    key = path[-1]
    value = parent[key]
    number = isinstance(value, (int, float)) and not isinstance(value, bool)
    if kind == "drop":
        del parent[key]
    elif kind == "misspell":
        if not isinstance(key, str) or len(key) < 2:
            return None
        items = [(k[:-1] if k == key else k, v) for k, v in parent.items()]
        parent.clear()
        parent.update(items)
    elif kind in ("string", "number", "list", "table", "bool"):
        parent[key] = {"string": "abc", "number": 7, "list": [1, 2], "table": {"a": 1}, "bool": True}[kind]
    elif kind in ("nan", "inf", "-inf"):
        parent[key] = float(kind)
    elif kind == "negative":
        parent[key] = -abs(value) - 1 if number else -3
    elif kind == "zero":
        parent[key] = 0 if isinstance(value, int) else 0.0
    elif kind == "huge":
        parent[key] = 10 ** 12 if isinstance(value, int) and not isinstance(value, bool) else 1e300
    elif kind == "empty":
        parent[key] = [] if not isinstance(value, dict) else {}
    elif kind == "repeat":
        parent[key] = value + value[:1] if isinstance(value, list) and value else [value, value]
    elif kind in ("shorten", "lengthen"):
        if not isinstance(value, list) or not value:
            return None
        parent[key] = value[:-1] if kind == "shorten" else value + value[-1:]
    return raw


def describe(name: str, path: KeyPath, kind: str) -> str:
    return f"{name}: {kind} {'.'.join(map(str, path))}"


def run_mutant(raw: Raw, name: str, work: Path, step_limit: int = 1) -> tuple[str | None, str | None]:
    """Write and run one mutant; returns (outcome, message) with outcome one of 'ran',
    'input', 'step'; raises AssertionError for anything the promise does not allow."""
    from petsc4py import PETSc
    from ancf_petsc import runner
    work.mkdir(parents=True, exist_ok=True)
    scene = work / name
    try:
        scene.write_text(tomli_w.dumps(raw))
    except (TypeError, ValueError):
        return None, None            # not expressible in TOML (tomli_w refuses it): not a mutant
    out = work / "out"
    opts = PETSc.Options()
    before = opts.getAll()
    try:
        runner.run(scene, out_dir=out, quiet=True, step_limit=step_limit)
        outcome, message = "ran", None
    except runner.INPUT_ERRORS as err:
        outcome, message = "input", str(err)
    except runner.RunFailed as err:
        outcome, message = "step", str(err)
    finally:
        for k in opts.getAll():
            if k not in before:
                opts.delValue(k)
        for k, v in before.items():
            opts.setValue(k, v)
    if outcome == "input":
        # "FILE: KEY: what is wrong", KEY a dotted path from a top-level key of the mutant
        # (a misspelt top-level key is named as it was written)
        m = re.match(rf"^{re.escape(name)}: ([^:]+): \S", message or "")
        first = re.split(r"[.\[ ]", m.group(1))[0] if m else None
        assert first in TOP_KEYS | set(raw), f"the message names no key: {message}"
        assert not out.exists(), f"an input error left a results folder: {message}"
        return outcome, message
    info = json.loads((out / "run.json").read_text())
    # a sequence of analyses (io/sequence.py): each in its subfolder, the folder's run.json lists them
    sequence = info.get("sequence")
    first = out / sequence[0]["folder"] if sequence else out
    reason = sequence[-1]["reason"] if sequence else info["reason"]
    if outcome == "ran":
        assert info["converged"] and info["exit_status"] == 0, info
        rows = (first / "history.csv").read_text().splitlines()
        assert len(rows) >= 2 and all(math.isfinite(float(v)) for v in rows[1].split(",")[1:3]), rows[:2]
    else:
        assert not info["converged"] and info["exit_status"] == 3 and reason == message, info
    return outcome, message


def normalised(message: str | None) -> str:
    """A message with its numbers and quoted values removed: the kind of message."""
    m = re.sub(r"'[^']*'|\"[^\"]*\"", "'…'", message or "")
    m = re.sub(r"[-+]?\d+(\.\d*)?([eE][-+]?\d+)?|nan|inf", "#", m)
    return re.sub(r"\[[^\]]*\]", "[…]", m)


# ----------------------------------------------------------------------------- file-level mutants
# (issue "Trust, round two"): what a scene file can be besides a wrong value
TEXT_KINDS = ("latin-1", "nul", "bom", "truncate", "flip", "deep-list", "deep-table", "binary")


def mutate_text(text: str, kind: str, where: float) -> bytes:
    """Bytes of a scene file mutated by `kind` at the relative position where (0..1)."""
    data = text.encode()
    at = int(where * max(len(data) - 1, 0))
    if kind == "latin-1":
        return ("title = \"Prüfstück\"\n" + text.split("\n", 1)[1]).encode("latin-1")
    if kind == "nul":
        return data[:at] + b"\x00" + data[at:]
    if kind == "bom":
        return b"\xef\xbb\xbf" + data
    if kind == "truncate":
        return data[:at]
    if kind == "flip":
        return data[:at] + bytes([data[at] ^ 0x5A]) + data[at + 1:] if data else data
    if kind == "deep-list":
        depth = 10 + int(where * 5000)
        return ("deep = " + "[" * depth + "1" + "]" * depth + "\n" + text).encode()
    if kind == "deep-table":
        depth = 10 + int(where * 200)
        return ("deep = " + "{ a = " * depth + "1" + " }" * depth + "\n" + text).encode()
    return bytes(range(256)) * 4


def run_text_mutant(data: bytes, name: str, work: Path) -> tuple[str | None, str | None]:
    """Run a mutated file; 'input' needs a message starting with the file's name, and no
    results folder; anything but 'ran', 'input', 'step' raises."""
    work.mkdir(parents=True, exist_ok=True)
    scene = work / name
    scene.write_bytes(data)
    from ancf_petsc import runner
    out = work / "out"
    try:
        runner.run(scene, out_dir=out, quiet=True, step_limit=1)
        return "ran", None
    except runner.INPUT_ERRORS as err:
        message = str(err)
        assert message.startswith((f"{scene}: ", f"{name}: ")), f"the message names no file: {message}"
        assert not out.exists(), f"an input error left a results folder: {message}"
        return "input", message
    except runner.RunFailed as err:
        return "step", str(err)


# ----------------------------------------------------------------------------- PETSc option mutants
PETSC_OPTIONS = ("snes_type", "ksp_type", "pc_type", "snes_linesearch_type", "pc_factor_mat_solver_type",
                 "pc_factor_mat_ordering_type", "snes_rtol", "snes_atol", "snes_max_it", "ksp_rtol", "ksp_max_it",
                 "snes_stol", "ts_alpha_radius", "mat_type_bogus", "snes_monitor")
PETSC_VALUES = ("nosuch", "", "123", "nan", "inf", "-inf", "-1", "1e400", "abc", "0", "1e-300", "true", "2")


def mutate_petsc(raw: Raw, option: str, value: Any) -> Raw:
    raw = copy.deepcopy(raw)
    raw.setdefault("petsc", {})[option] = value
    return raw


# ----------------------------------------------------------------------------- results-folder mutants
FOLDER_KINDS = ("absolute path", "parent path", "nested path", "symlink", "drop entry key", "wrong type",
                "state not a table", "delete fields.h5", "delete history.csv", "delete state.json",
                "delete scene.json", "delete checkpoint", "truncate fields.h5", "truncate checkpoint",
                "flip checkpoint", "flip fields.h5", "blank history line", "garbage scene.json",
                "another lock", "tmp leftovers")


def mutate_folder(folder: Path, kind: str, victim: Path) -> None:
    """Damage a finished dynamic run's folder (io/restart.py layout) by `kind`; victim: a
    file outside the folder that a path trick would aim at (it must survive)."""
    restart = folder / "restart"
    state_path = restart / "state.json"
    state = json.loads(state_path.read_text())
    entry = state["checkpoints"][0]
    newest = restart / entry["file"]
    if kind in ("absolute path", "parent path", "nested path"):
        entry["file"] = {"absolute path": str(victim), "parent path": f"../../{victim.name}",
                         "nested path": f"sub/../../{victim.name}"}[kind]
    elif kind == "symlink":
        newest.unlink()
        newest.symlink_to(victim)
    elif kind == "drop entry key":
        del entry["step"]
    elif kind == "wrong type":
        entry["time"] = "soon"
    elif kind == "state not a table":
        state = [state]
    elif kind.startswith("delete "):
        target = {"fields.h5": folder / "fields.h5", "history.csv": folder / "history.csv",
                  "state.json": state_path, "scene.json": restart / "scene.json", "checkpoint": newest}[kind[7:]]
        target.unlink()
    elif kind.startswith(("truncate ", "flip ")):
        target = newest if kind.endswith("checkpoint") else folder / "fields.h5"
        data = bytearray(target.read_bytes())
        if kind.startswith("truncate"):
            data = data[: len(data) // 3]
        else:
            for i in range(len(data) // 3, 2 * len(data) // 3, 97):
                data[i] ^= 0xFF
        target.write_bytes(bytes(data))
    elif kind == "blank history line":
        lines = (folder / "history.csv").read_text().splitlines()
        (folder / "history.csv").write_text("\n".join(lines[:3] + [""] + lines[3:]) + "\n")
    elif kind == "garbage scene.json":
        (restart / "scene.json").write_text("{not json")
    elif kind == "another lock":
        import os
        import socket
        (folder / ".ancf-petsc.lock").write_text(json.dumps({"host": socket.gethostname(), "pid": os.getpid(),
                                                              "since": "now"}))
    elif kind == "tmp leftovers":
        (folder / "run.json.tmp").write_text("{")
        (restart / "checkpoint_999.h5.tmp").write_bytes(b"x")
    if kind not in ("state not a table",) and state_path.exists() and not kind.startswith(("delete state", "symlink")):
        state_path.write_text(json.dumps(state))
    elif kind == "state not a table":
        state_path.write_text(json.dumps(state))


def snapshot(folder: Path) -> dict[str, bytes | None]:
    return {str(p.relative_to(folder)): (p.read_bytes() if p.is_file() else None)
            for p in sorted(folder.rglob("*")) if p.is_file() or p.is_symlink()}


def run_folder_mutant(scene: Path, folder: Path, victim: Path, t_end: float) -> tuple[str | None, str | None]:
    """Restart a damaged folder in-process: 'ran' (the damage did not matter or a damaged
    checkpoint was skipped), or 'input' with a message naming --restart / the folder and
    the folder left as it was; the victim always survives."""
    from ancf_petsc import runner
    before = snapshot(folder)
    try:
        runner.run(scene, restart=folder, overrides=[f"analysis.t_end={t_end!r}"], quiet=True)
        outcome, message = "ran", None
    except runner.INPUT_ERRORS as err:
        outcome, message = "input", str(err)
        assert message.startswith(("--restart", str(folder))), f"the message names no folder: {message}"
        after = snapshot(folder)
        assert after == before, f"a refused restart changed {sorted(set(after) ^ set(before)) or 'files'}: {message}"
    assert victim.read_text() == "precious", "the file outside the folder was changed"
    if outcome == "ran":
        info = json.loads((folder / "run.json").read_text())
        assert info["exit_status"] == 0 and info["finished"], info
    return outcome, message
