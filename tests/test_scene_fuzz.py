"""Fuzzed scene input (issue "Trust", item 3): every mutant of a runs/ scene either runs its
first step, or stops with a message naming a key and nothing written (exit 2), or reports
a first step that could not be converged (exit 3) in run.json.  Never a traceback.

500 draws here (derandomized, so CI sees the same ones every time; ~10 s); the long
sweep with its statistics is `scripts/bench fuzz` (bench/fuzz.md).
"""
import tempfile
from collections import Counter
from pathlib import Path

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import scene_fuzz as fz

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
    over the reader's checks, not one message repeated; prints the figures the README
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
