"""Fuzzed scene input (issue "Trust", item 3): every mutant of a runs/ scene either runs its
first step, or stops with a message naming a key and nothing written (exit 2), or reports
a first step that could not be converged (exit 3) in run.json.  Never a traceback.

500 draws here (derandomized, so CI sees the same ones every time; ~10 s); the long
sweep with its statistics is `scripts/bench fuzz` (bench/fuzz.md).
"""
import tempfile
from collections import Counter
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ancf_petsc.bench import scene_fuzz as fz
from test_joints import scene_text

# one pytest worker for the module (scripts/test: --dist loadgroup): the count of outcomes below
# reads what the mutants before it saw
pytestmark = pytest.mark.xdist_group("scene_fuzz")

BASES = fz.base_scenes()
PATHS = {name: fz.paths(raw) for name, raw in BASES.items()}
SEEN = Counter()


def test_every_base_scene_runs_its_first_step(tmp_path):
    """The unmutated (coarsened) scenes all run: a mutant's refusal is the mutation's doing."""
    for name, raw in BASES.items():
        outcome, message = fz.run_mutant(raw, name, tmp_path / name)
        assert outcome == "ran", (name, message)


@settings(max_examples=500, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(st.data())
def test_mutated_scenes_run_or_name_the_key(data):
    name = data.draw(st.sampled_from(sorted(BASES)), label="scene")
    path = data.draw(st.sampled_from(PATHS[name]), label="path")
    kind = data.draw(st.sampled_from(fz.KINDS), label="kind")
    raw = fz.mutate(BASES[name], path, kind)
    if raw is None:
        return
    with tempfile.TemporaryDirectory() as work:
        try:
            outcome, message = fz.run_mutant(raw, name, Path(work))
        except Exception as err:
            raise AssertionError(f"{fz.describe(name, path, kind)}: {type(err).__name__}: {err}") from err
    SEEN[(outcome, fz.normalised(message))] += 1


def test_the_fuzz_saw_many_kinds_of_outcome():
    """After the mutants above (same file, run before this test): the sweep really spread
    over the reader's checks, not one message repeated; prints the figures docs/guide/promises.md
    quotes (`.venv/bin/python -m pytest -s tests/test_scene_fuzz.py`)."""
    import pytest
    if not SEEN:
        pytest.skip("runs after test_mutated_scenes_run_or_name_the_key")
    total = sum(SEEN.values())
    by_outcome = Counter()
    for (outcome, _), n in SEEN.items():
        by_outcome[outcome] += n
    print(f"\nscene fuzz: {total} mutants: {by_outcome['ran']} ran their first step, {by_outcome['input']} refused "
          f"naming the key, {by_outcome['step']} reported an unconverged first step; "
          f"{len(SEEN)} distinct messages")
    assert by_outcome["ran"] > 0 and by_outcome["input"] > 0
    assert len(SEEN) >= 50


# ----------------------------------------------------------------------------- the kinds of issue "Trust, round two"
TEXT_SEEN = Counter()


@settings(max_examples=60, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(st.data())
def test_mutated_scene_files_run_or_name_the_cause(data):
    """Encodings, NUL bytes, a byte-order mark, truncation, a flipped byte, nesting
    thousands deep: each runs, or is refused naming the file with nothing written."""
    name = data.draw(st.sampled_from(sorted(BASES)), label="scene")
    kind = data.draw(st.sampled_from(fz.TEXT_KINDS), label="kind")
    where = data.draw(st.floats(0.0, 1.0), label="where")
    text = (fz.RUNS / name).read_text()
    if "points" in text:                 # a grid surface names its points file relative to the scene
        return
    with tempfile.TemporaryDirectory() as work:
        try:
            outcome, message = fz.run_text_mutant(fz.mutate_text(text, kind, where), name, Path(work))
        except Exception as err:
            raise AssertionError(f"{name}: {kind} at {where}: {type(err).__name__}: {err}") from err
    TEXT_SEEN[(kind, outcome)] += 1


@settings(max_examples=60, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(st.data())
def test_mutated_petsc_options_run_or_name_the_option(data):
    """A [petsc] option of our solvers set to a bogus type, a non-number, NaN, ±inf, a
    negative or an overflowing value: the run goes, or exit 2 names petsc.OPTION."""
    name = data.draw(st.sampled_from(sorted(BASES)), label="scene")
    option = data.draw(st.sampled_from(fz.PETSC_OPTIONS), label="option")
    value = data.draw(st.sampled_from(fz.PETSC_VALUES), label="value")
    raw = fz.mutate_petsc(BASES[name], option, value)
    with tempfile.TemporaryDirectory() as work:
        try:
            outcome, message = fz.run_mutant(raw, name, Path(work))
        except Exception as err:
            raise AssertionError(f"{name}: petsc.{option} = {value!r}: {type(err).__name__}: {err}") from err
    if outcome == "input" and message.split(": ")[1].startswith("petsc."):
        assert f"petsc.{option}" in message, message


# the pendulum of the joint tests, 3 x 3, 30 steps; a checkpoint at every field step
FOLDER_SCENE = dict(n=3, t_end=0.003, every=5)
FOLDER_SETS = ["output.checkpoint_interval=0"]


@pytest.fixture(scope="module")
def finished_folder(tmp_path_factory):
    """A finished 30-step pendulum run with a checkpoint at every field step (made once)."""
    from ancf_petsc import runner
    base = tmp_path_factory.mktemp("folder")
    scene = base / "p.toml"
    scene.write_text(scene_text(**FOLDER_SCENE))
    runner.run(scene, out_dir=base / "out", quiet=True, overrides=FOLDER_SETS)
    return scene, base / "out"


@settings(max_examples=40, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(st.data())
def test_damaged_results_folders_restart_or_are_refused_untouched(finished_folder, data):
    """Path tricks in state.json (absolute, ../, a symlink), keys dropped or of the wrong
    type, deleted, truncated or flipped files, a held lock, stale temporaries: --restart
    continues (a damaged checkpoint skipped), or is refused naming the folder with every
    file as it was; a file outside the folder is never touched."""
    import shutil
    scene, folder = finished_folder
    kind = data.draw(st.sampled_from(fz.FOLDER_KINDS), label="kind")
    with tempfile.TemporaryDirectory() as work:
        work = Path(work)
        victim = work / "victim.txt"
        victim.write_text("precious")
        copy = work / "deep" / "out"
        shutil.copytree(folder, copy, symlinks=True)
        fz.mutate_folder(copy, kind, victim)
        try:
            fz.run_folder_mutant(scene, copy, victim, t_end=0.004)
        except Exception as err:
            raise AssertionError(f"{kind}: {type(err).__name__}: {err}") from err
