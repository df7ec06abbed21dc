"""The Python front door: the same scenes, validation and runs as the `ancf-petsc` command.

    from ancf_petsc import Scene, run, Results
    scene = Scene.from_toml("runs/li2021_5_1_strip_plastic.toml")
    thin = scene.with_overrides({"body.strip.thickness": 0.05, "body.strip.thickness_points": 9})
    res = run(thin, out="results/thin", petsc_options={"snes_monitor": None})
    w, F = res.history["wA"], res.history["F"]

A Scene holds the raw table (what a TOML file says) and is validated when built, with the
messages of the file reader (io/scene.py: they name the key); `with_overrides` takes what
`--set` takes, as Python values.  `run` is runner.run: it raises SceneError / ModelError /
SolverOptionError for bad input (nothing written), RunFailed when a step cannot be
converged (the finished steps are in `out`: `Results(out)` opens them) and InternalError
otherwise.  Under mpirun every rank calls `run` with the same arguments and every rank gets
a Results of the same folder (it reads files, written and closed when `run` returns).
"""
import copy
import json
import math
from pathlib import Path
from typing import Any, Mapping, Optional, Union

import numpy as np

from .io.scene import SceneError, apply_set, read_raw, scene_from_raw

__all__ = ["Results", "Scene", "run"]


def _toml_value(v: object, key: str) -> str:
    """A Python value as the TOML text `--set` takes."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        if not math.isfinite(v):
            raise SceneError(f"{key}: must be a finite number, got {v!r}")
        return repr(float(v))
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (list, tuple, np.ndarray)):
        return "[" + ", ".join(_toml_value(x, key) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k} = {_toml_value(x, f'{key}.{k}')}" for k, x in v.items()) + "}"
    raise SceneError(f"{key}: a {type(v).__name__} has no TOML form (numbers, strings, booleans, lists, tables)")


class Scene:
    """A validated scene (docs/scenes_contract.md).  `raw` is the table as a file would
    give it; `name` names it in messages and is the default results folder's name."""

    def __init__(self, raw: Mapping[str, Any], name: str = "scene"):
        from .io.sequence import AnalysisSequence, is_sequence
        self.raw = copy.deepcopy(dict(raw))
        self.name = str(name)
        if is_sequence(self.raw):
            # a sequence of analyses: each validated; `validated` is the first one's scene
            self.validated = AnalysisSequence(self.raw, file=self.name).validate_all()[0][1]
        else:
            self.validated, _ = scene_from_raw(self.raw, file=self.name)

    @classmethod
    def from_toml(cls, path: Union[str, Path]) -> "Scene":
        return cls(read_raw(path), name=Path(path).name)

    @classmethod
    def from_dict(cls, table: Mapping[str, Any], name: str = "scene") -> "Scene":
        return cls(table, name=name)

    def with_overrides(self, overrides: Mapping[str, Any]) -> "Scene":
        """A new Scene with {"dotted.key": value} set as `--set dotted.key=value` would
        (`body.NAME.key` addresses a body by name)."""
        raw = copy.deepcopy(self.raw)
        for key, value in dict(overrides).items():
            apply_set(raw, f"{key}={_toml_value(value, key)}", file=self.name)
        return Scene(raw, name=self.name)

    @property
    def stem(self) -> str:
        return Path(self.name).stem

    def __repr__(self) -> str:
        return f"Scene({self.name!r}: {len(self.raw.get('body', []))} bodies, analysis {self.validated['analysis'].type})"


def run(scene: Union["Scene", str, Path], out: Optional[Union[str, Path]] = None,
        petsc_options: Optional[Mapping[str, Any]] = None, quiet: bool = True,
        restart: Optional[Union[str, Path]] = None, step_limit: Optional[int] = None) -> "Results":
    """Run a Scene (or a scene file's path); returns the Results of `out` (default
    results/<scene name>).  petsc_options: {"snes_monitor": None, "ksp_type": "gmres", ...}
    as on the command line (a leading '-' is optional; None: a flag)."""
    from petsc4py import PETSc
    from .runner import run as run_scene
    from .solvers.options import OptionsScope
    with OptionsScope() as scope:         # command-line options for this run, put back after it
        scope.override({k.lstrip("-"): v for k, v in (petsc_options or {}).items()})
        out_dir = run_scene(scene, out_dir=out, quiet=quiet, restart=restart, step_limit=step_limit)
    # rank 0 writes run.json last: no rank opens the folder before it is complete
    PETSc.COMM_WORLD.barrier()
    return Results(out_dir)


class Results:
    """A result folder (history.csv, fields.h5/.xdmf, run.json), read lazily."""

    def __init__(self, path: Union[str, Path]):
        self.path = Path(path)
        if not (self.path / "run.json").exists() and not (self.path / "history.csv").exists():
            raise FileNotFoundError(f"{self.path}: not a result folder (no run.json, no history.csv)")
        self._history: Optional[dict[str, np.ndarray]] = None

    def analysis(self, name: str) -> "Results":
        """The Results of the analysis `name` of a sequence (its subfolder)."""
        return Results(self.path / name)

    def table(self, file: str = "modes.csv") -> dict[str, np.ndarray]:
        """A table an analysis writes beside history.csv (modes.csv, buckling.csv) as
        {column: numpy array}."""
        import csv
        with open(self.path / file) as f:
            rows = list(csv.DictReader(f))
        if not rows:
            raise KeyError(f"{self.path / file}: no rows")
        return {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}

    @property
    def info(self) -> dict[str, Any]:
        """run.json as a dict (converged, finished, reason, work, path, timings ...)."""
        info: dict[str, Any] = json.loads((self.path / "run.json").read_text())
        return info

    @property
    def history(self) -> dict[str, np.ndarray]:
        """history.csv as {column: numpy array} (step, time, load_factor, iterations, probes)."""
        if self._history is None:
            from .plot import read_history
            self._history = read_history(self.path)
        return self._history

    @property
    def steps(self) -> np.ndarray:
        return self.history["step"]

    @property
    def times(self) -> np.ndarray:
        return self.history["time"]

    def field_times(self) -> np.ndarray:
        """The history time of each state in fields.h5 (0: the reference state)."""
        from .io.export import state_times
        return np.array(state_times(self.path))

    def field_steps(self) -> np.ndarray:
        """The analysis step of each state in fields.h5 (0: the reference state)."""
        times, h = self.field_times(), self.history
        steps = [0]
        for t in times[1:]:
            match = np.flatnonzero(h["time"] == t)      # both files write repr(float): exact
            steps.append(int(h["step"][match[-1]]) if match.size else -1)
        return np.array(steps)

    def field(self, name: str, step: int = -1) -> np.ndarray:
        """A field of fields.h5 (position, displacement: nodes x 3; eps_p_layers: elements
        x layers; eps_p_max) at an analysis step (0: the reference state, -1: the last
        written); fields are written every output.every steps and at the last."""
        import h5py
        steps = self.field_steps()
        if step == -1:
            row = len(steps) - 1
        else:
            hit = np.flatnonzero(steps == step)
            if not hit.size:
                raise KeyError(f"{self.path}: no fields at step {step} (written at steps "
                               f"{', '.join(map(str, steps[:12]))}{' ...' if len(steps) > 12 else ''})")
            row = int(hit[-1])
        with h5py.File(self.path / "fields.h5", "r") as f:
            if name not in f:
                raise KeyError(f"{self.path}: no field {name!r} (fields: {', '.join(f)})")
            value: np.ndarray = f[name][row]
            return value

    def __repr__(self) -> str:
        return f"Results({str(self.path)!r})"
