"""Run a scene (docs/scenes_contract.md): one analysis (single_run.py: prepare → set_up →
solve) or a sequence of them (sequence_runner.py); `check` validates without solving.
"""
import time
from pathlib import Path
from typing import Any, Optional, Sequence, Union

from petsc4py import PETSc

from .io.run_record import RunFailed
from .io.scene import overridden, read_raw
from .io.sequence import AnalysisSequence, is_sequence
from .sequence_runner import SequenceStep, run_sequence
from .single_run import INPUT_ERRORS, STEP_FAILURES, prepare, results_folder, scene_names, set_up, solve
from .solvers import options

__all__ = ["INPUT_ERRORS", "RunFailed", "STEP_FAILURES", "check", "prepare", "results_folder", "run", "set_up",
           "solve"]


def run(scene_file: Any, out_dir: Optional[Union[str, Path]] = None, overrides: Sequence[str] = (), quiet: bool = False,
        restart: Optional[Union[str, Path]] = None, step_limit: Optional[int] = None) -> Path:
    """Run a scene; restart = a result folder with a checkpoint to continue (dynamics; a
    sequence continues after its last boundary checkpoint, sequence_runner.py);
    step_limit = stop (successfully, run.json "finished": false) after that many steps.
    The scene's PETSc options and the solvers' defaults are in the options database for
    this run only.

    Bad input raises SceneError / ModelError / RestartError / SolverOptionError before
    anything is written; a step that cannot be converged or an interrupt raises RunFailed
    after run.json records it; anything else raises InternalError after run.json and
    error.log record it."""
    t_start, comm = time.perf_counter(), PETSc.COMM_WORLD
    log = (lambda *a: None) if quiet or comm.getRank() else (lambda *a: print(*a, flush=True))
    raw = _raw_of(scene_file, overrides)
    if is_sequence(raw):
        return run_sequence(scene_file, raw, out_dir, log, restart, step_limit)
    PETSc.Log.begin()
    stages = PETSc.Log.Stage("ANCF setup"), PETSc.Log.Stage("ANCF solve")
    with options.OptionsScope() as scope:
        stages[0].push()
        try:
            r = set_up(scene_file, out_dir, overrides, restart, scope, log)
        finally:
            stages[0].pop()
        try:
            solve(r, scene_file, stages, t_start, log, step_limit)
        finally:
            r.lock.release()
    return r.out_dir


def check(scene_file: Any, overrides: Sequence[str] = ()) -> tuple[Any, int]:
    """Validate a scene (each analysis of a sequence) and build its model (the first
    analysis'): (model, the number of analyses); nothing is written."""
    raw = _raw_of(scene_file, overrides)
    if not is_sequence(raw):
        return prepare(scene_file, overrides)[1], 1
    name, _ = scene_names(scene_file)
    steps = AnalysisSequence(raw, file=name).validate_all()
    _, model = prepare(SequenceStep(*steps[0], name))
    return model, len(steps)


def _raw_of(scene_file: Any, overrides: Sequence[str]) -> dict[str, Any]:
    """The raw table of a scene file or api.Scene with the overrides applied (not validated)."""
    name, _ = scene_names(scene_file)
    return overridden(scene_file.raw if hasattr(scene_file, "raw") else read_raw(scene_file), overrides, name)
