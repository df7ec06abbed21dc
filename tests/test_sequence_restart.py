"""`--restart` of a sequence of analyses (sequence_runner.py, io/boundary.py): after each
analysis that finished, the state it leaves is stored; a restart keeps the analyses up to
there, runs the next again from the stored state (a dynamic one from its own checkpoint),
then the rest; and refuses a scene or a folder it cannot trust, naming why."""
import csv
import json
import os
import tomllib

import numpy as np
import pytest
import tomli_w

from ancf_petsc.io.restart import RestartError
from ancf_petsc.runner import RunFailed, run
from conftest import RUNS, read_history, run_cli

STRIP = RUNS / "strip_pretension_modes.toml"


def modes_of(folder):
    with open(folder / "modes.csv") as f:
        return np.array([float(r["omega"]) for r in csv.DictReader(f)])


def three_analyses(path, **more):
    """The pre-stressed strip: its pretension, then a pressure in a second static analysis
    ("more", its settings `more`), then its modes about that state."""
    raw = tomllib.loads(STRIP.read_text())
    raw["load"].append({"type": "pressure", "at": ["strip:all"], "value": -2000.0, "analysis": "more"})
    raw["analysis"].insert(1, {"name": "more", "type": "static", "steps": 2, "tolerance": 1e-10, **more})
    path.write_text(tomli_w.dumps(raw))
    return path


def test_a_failed_analysis_runs_again_from_the_boundary_before_it(tmp_path):
    """The second analysis fails (one Newton iteration, no cut-back: exit 3); the restart,
    its settings mended, leaves the pretension's results as they were (a torn temporary of a
    boundary write is removed when it takes the folder) and ends with the
    frequencies of the uninterrupted run to round-off (1e-12: the same state, stored and read
    back bit for bit, the same arithmetic after it)."""
    scene = three_analyses(tmp_path / "three.toml")
    run(scene, tmp_path / "whole", quiet=True)
    bad = three_analyses(tmp_path / "bad.toml", max_iterations=1, max_cutbacks=0)
    with pytest.raises(RunFailed):
        run(bad, tmp_path / "cut", quiet=True)
    top = json.loads((tmp_path / "cut" / "run.json").read_text())
    assert top["exit_status"] == 3 and not top["finished"] and len(top["sequence"]) == 2
    kept = (tmp_path / "cut" / "pretension" / "history.csv").read_bytes()
    stamp = os.stat(tmp_path / "cut" / "pretension" / "run.json").st_mtime_ns
    torn = tmp_path / "cut" / "boundary-checkpoints" / "after_1.h5.tmp"      # (a kill while it was written)
    torn.write_bytes(b"torn")
    run(scene, quiet=True, restart=tmp_path / "cut")
    assert not torn.exists()
    assert (tmp_path / "cut" / "pretension" / "history.csv").read_bytes() == kept
    assert os.stat(tmp_path / "cut" / "pretension" / "run.json").st_mtime_ns == stamp
    whole, cut = modes_of(tmp_path / "whole" / "modes"), modes_of(tmp_path / "cut" / "modes")
    assert np.allclose(cut, whole, rtol=1e-12, atol=0), (cut, whole)
    top = json.loads((tmp_path / "cut" / "run.json").read_text())
    assert top["exit_status"] == 0 and top["finished"] and top["restarted_after"] == "pretension"
    assert [o["name"] for o in top["sequence"]] == ["pretension", "more", "modes"]


def test_an_appended_analysis_runs_alone_from_where_the_sequence_ended(tmp_path):
    """A finished sequence (pretension, modes) with a third analysis appended (the modes
    again): the restart runs only that one, from the state the boundary stored, and finds
    the same frequencies (1e-12); without the appended analysis it refuses: nothing to do."""
    run(STRIP, tmp_path / "o", quiet=True)
    with pytest.raises(RestartError, match="finished.*nothing to continue"):
        run(STRIP, quiet=True, restart=tmp_path / "o")
    raw = tomllib.loads(STRIP.read_text())
    raw["analysis"].append({"name": "again", "type": "modal", "modes": 3})
    (tmp_path / "more.toml").write_text(tomli_w.dumps(raw))
    stamp = os.stat(tmp_path / "o" / "modes" / "modes.csv").st_mtime_ns
    run(tmp_path / "more.toml", quiet=True, restart=tmp_path / "o")
    assert os.stat(tmp_path / "o" / "modes" / "modes.csv").st_mtime_ns == stamp
    assert np.allclose(modes_of(tmp_path / "o" / "again"), modes_of(tmp_path / "o" / "modes"), rtol=1e-12, atol=0)


@pytest.mark.mpi
def test_a_dynamic_analysis_stopped_in_a_sequence_continues_from_its_checkpoint_on_two_ranks(tmp_path):
    """The pretension, then dynamics under a suddenly applied pressure, stopped after 25 of
    60 steps (--max-steps: the sequence ends there, unfinished); restarted on 2 ranks it
    continues the dynamic analysis from its checkpoint and ends on the uninterrupted run's
    path (1e-12 of the swing: the 2 ranks' sums in another order)."""
    raw = tomllib.loads(STRIP.read_text())
    raw["load"].append({"type": "pressure", "at": ["strip:all"], "value": -2000.0, "analysis": "shake"})
    raw["analysis"][1] = {"name": "shake", "type": "dynamic", "dt": 1e-4, "t_end": 6e-3}
    raw["output"] = {"every": 10, "checkpoint_interval": 0.0}
    scene = tmp_path / "dyn.toml"
    scene.write_text(tomli_w.dumps(raw))
    run_cli(["run", scene, "--out", tmp_path / "whole", "--quiet"])
    run_cli(["run", scene, "--out", tmp_path / "cut", "--quiet", "--max-steps", "25"])
    top = json.loads((tmp_path / "cut" / "run.json").read_text())
    assert top["exit_status"] == 0 and not top["finished"]
    run_cli(["run", scene, "--restart", tmp_path / "cut", "--quiet"], ranks=2)
    whole, cut = read_history(tmp_path / "whole" / "shake"), read_history(tmp_path / "cut" / "shake")
    a, b = np.asarray(whole["w_mid"]), np.asarray(cut["w_mid"])
    assert len(a) == len(b) == 60
    assert np.abs(a - b).max() < 1e-12 * np.ptp(a), np.abs(a - b).max()
    top = json.loads((tmp_path / "cut" / "run.json").read_text())
    assert top["finished"] and top["ranks"] == 2 and top["restarted_after"] == "pretension"


def test_a_sequence_restart_refuses_what_it_cannot_trust(tmp_path):
    """A changed model under a finished analysis (named: the key, both values, the
    analysis); a boundary file named outside its folder (refused, the named file kept); a
    damaged boundary file; a folder in which no analysis finished."""
    scene = three_analyses(tmp_path / "three.toml")
    bad = three_analyses(tmp_path / "bad.toml", max_iterations=1, max_cutbacks=0)
    with pytest.raises(RunFailed):
        run(bad, tmp_path / "cut", quiet=True)
    with pytest.raises(RestartError, match=r"'pretension' finished with another scene.*material\.steel\.E"):
        run(scene, quiet=True, restart=tmp_path / "cut", overrides=["material.steel.E=2.0e11"])
    state = tmp_path / "cut" / "boundary-checkpoints" / "state.json"
    good = state.read_text()
    outside = tmp_path / "precious.h5"
    outside.write_text("not yours")
    state.write_text(good.replace('"file": "after_0.h5"', f'"file": "{outside}"'))
    with pytest.raises(RestartError, match="not this folder's boundary checkpoint"):
        run(scene, quiet=True, restart=tmp_path / "cut")
    assert outside.read_text() == "not yours"
    state.write_text(good)
    with open(tmp_path / "cut" / "boundary-checkpoints" / "after_0.h5", "r+b") as f:
        f.seek(100)
        f.write(b"\0\1\2\3")
    with pytest.raises(RestartError, match="is damaged"):
        run(scene, quiet=True, restart=tmp_path / "cut")
    first_fails = three_analyses(tmp_path / "first.toml")
    raw = tomllib.loads(first_fails.read_text())
    raw["analysis"][0].update(max_iterations=1, max_cutbacks=0)
    first_fails.write_text(tomli_w.dumps(raw))
    with pytest.raises(RunFailed):
        run(first_fails, tmp_path / "none", quiet=True)
    with pytest.raises(RestartError, match="no analysis of the sequence finished"):
        run(scene, quiet=True, restart=tmp_path / "none")
