"""Trust, round two (issue 30): a restart reads only what it wrote, checkpoints and field
steps prove their bytes, one run per results folder, refusals leave the folder as it was.

Each test reproduces an attack or a fault that broke the promise before (README "What we
promise"): a path planted in restart/state.json, flipped bytes in a checkpoint or in
fields.h5, a deleted or truncated fields.h5, two runs into one folder, a restart of
another scene or with a smaller t_end."""
import json
import os
import socket
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest

from conftest import MPI_ENV, ROOT, read_history, run_cli
from test_joints import scene_text

# an elastic pendulum, 40 steps of 1e-4 s, a field step and a checkpoint every 5 steps
# (checkpoint_interval = 0): restart/ keeps the checkpoints of steps 40 and 35
SHORT = dict(t_end=0.004, every=5, tol=1e-10)
CHECKPOINT_EVERY_FIELD_STEP = "output.checkpoint_interval=0"


def _finished_run(tmp_path, name="out", **kw):
    scene = tmp_path / f"{name}.toml"
    scene.write_text(scene_text(**{**SHORT, **kw}))
    out = tmp_path / name
    run_cli(["run", scene, "--out", out, "--quiet", "--set", CHECKPOINT_EVERY_FIELD_STEP])
    return scene, out


def _state(out):
    return json.loads((out / "restart" / "state.json").read_text())


def _restart(scene, out, t_end=0.006, *extra):
    return run_cli(["run", scene, "--restart", out, "--quiet", "--set", f"analysis.t_end={t_end!r}", *extra],
                   check=False)


def _snapshot(folder):
    """Every file below folder with its bytes (what a refusal must leave as it was)."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def _whole(tmp_path, t_end):
    scene = tmp_path / "whole.toml"
    scene.write_text(scene_text(**{**SHORT, "t_end": t_end}))
    run_cli(["run", scene, "--out", tmp_path / "whole", "--quiet"])
    return read_history(tmp_path / "whole")


def _same_history(a, b):
    """The continued run repeats the uninterrupted one (same ranks: round-off, 1e-12 as
    test_joints::test_restart_equals_the_uninterrupted_run), and the held pin's columns,
    which are round-off themselves (~1e-30 m), to 1e-20 absolute."""
    assert len(a["step"]) == len(b["step"])
    for k in a:
        assert np.abs(a[k] - b[k]).max() <= 1e-12 * np.abs(a[k]).max() + 1e-20, k


# ----------------------------------------------------------------------------- 1. restart reads only what it wrote
@pytest.mark.parametrize("planted", ["absolute", "relative"])
def test_a_path_planted_in_state_json_refuses_the_restart_and_deletes_nothing(tmp_path, planted):
    """Before: a killed run's state.json naming "/some/path/victim.txt" made --restart delete
    it (old checkpoints were dropped by the name in the file).  Now any name that is not
    a bare checkpoint_<step>.h5 refuses the restart (exit 2) and the folder, the victim
    included, is left byte for byte."""
    scene, out = _finished_run(tmp_path)
    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    state = _state(out)
    # a third entry: the next checkpoint would have dropped it by its name
    state["checkpoints"].append({**state["checkpoints"][-1],
                                 "file": str(victim) if planted == "absolute" else "../../victim.txt"})
    (out / "restart" / "state.json").write_text(json.dumps(state))
    before = _snapshot(out)
    proc = _restart(scene, out)
    assert proc.returncode == 2, proc.stderr
    assert "checkpoints[2].file" in proc.stderr and "not a checkpoint of this folder" in proc.stderr
    assert victim.read_text() == "precious"
    assert _snapshot(out) == before


def test_state_json_of_the_wrong_shape_is_refused_by_name(tmp_path):
    scene, out = _finished_run(tmp_path)
    for bad, words in (({"format": 2, "checkpoints": {}}, "not a checkpoint list"),
                       ({"format": 2, "checkpoints": [{"file": "checkpoint_40.h5"}]}, "checkpoints[0].step"),
                       ([1, 2], "not a checkpoint list")):
        (out / "restart" / "state.json").write_text(json.dumps(bad))
        proc = _restart(scene, out)
        assert proc.returncode == 2 and words in proc.stderr, (bad, proc.stderr)
        assert "Traceback" not in proc.stderr


def test_a_restart_refuses_a_changed_scene_naming_the_key_and_keeps_run_json(tmp_path):
    """Before: a changed density was accepted without comment, and a changed joint type was
    refused only after run.json had been rewritten.  Now the validated scene is compared
    with restart/scene.json before anything is written; the keys a restart may change
    (t_end, output, Newton settings, PETSc options) pass."""
    scene, out = _finished_run(tmp_path)
    before = _snapshot(out)
    for change, key in (("material.m.density=1900.0", "material.m.density"),
                        ('joint.0.type="clamp"', "joint.0.type"),
                        ("analysis.dt=5e-5", "analysis.dt")):
        proc = _restart(scene, out, 0.006, "--set", change)
        assert proc.returncode == 2, (change, proc.stderr)
        assert f"differs from the checkpointed one in {key} (checkpoint" in proc.stderr, proc.stderr
        assert _snapshot(out) == before, change
    # another scene's folder: refused by its coordinates, the folder left alone
    other = tmp_path / "other.toml"
    other.write_text(scene_text(**{**SHORT, "n": 6}))
    proc = run_cli(["run", other, "--restart", out, "--quiet"], check=False)
    assert proc.returncode == 2 and "not the same model" in proc.stderr, proc.stderr
    assert _snapshot(out) == before
    # what may change: Newton's tolerance and the output
    proc = _restart(scene, out, 0.005, "--set", "analysis.tolerance=1e-9", "--set", "output.every=2")
    assert proc.returncode == 0, proc.stderr


def test_a_restart_below_the_checkpoint_time_or_elsewhere_is_refused(tmp_path):
    """Before: t_end below the checkpoint's time 'reached the end' with history past t_end,
    and --out beside --restart was ignored."""
    scene, out = _finished_run(tmp_path)
    before = _snapshot(out)
    for t_end in (0.002, 0.004):
        proc = _restart(scene, out, t_end)
        assert proc.returncode == 2 and "nothing to continue" in proc.stderr, proc.stderr
    proc = _restart(scene, out, 0.006, "--out", str(tmp_path / "elsewhere"))
    assert proc.returncode == 2 and "--out" in proc.stderr and "beside --restart" in proc.stderr
    assert not (tmp_path / "elsewhere").exists()
    assert _snapshot(out) == before


# ----------------------------------------------------------------------------- 2. checksums
def _flip(path, count=200, seed=0):
    """Flip `count` bytes in the middle third of a file (the datasets; not the superblock)."""
    data = bytearray(path.read_bytes())
    rng = np.random.default_rng(seed)
    for i in rng.choice(np.arange(len(data) // 3, 2 * len(data) // 3), size=count, replace=False):
        data[i] ^= 0xFF
    path.write_bytes(bytes(data))


def test_a_damaged_checkpoint_is_skipped_with_one_line_and_the_previous_one_used(tmp_path):
    """Before: 200 flipped bytes in a checkpoint were used without a word (the continued run
    3.3e-4 off).  Now its SHA-256 (state.json) fails: one line, the checkpoint before it
    is used, and the continued run equals the uninterrupted one."""
    scene, out = _finished_run(tmp_path)
    newest, previous = _state(out)["checkpoints"]
    _flip(out / "restart" / newest["file"])
    proc = _restart(scene, out, 0.006)
    assert proc.returncode == 0, proc.stderr
    lines = [ln for ln in (proc.stdout + proc.stderr).splitlines() if "skipping" in ln]
    assert len(lines) == 1 and f"step {newest['step']}" in lines[0] and "damaged" in lines[0], lines
    _same_history(_whole(tmp_path, 0.006), read_history(out))
    assert json.loads((out / "run.json").read_text())["exit_status"] == 0


@pytest.mark.parametrize("damage", ["deleted", "truncated", "one value changed"])
def test_a_missing_or_damaged_fields_h5_refuses_the_restart_before_any_step(tmp_path, damage):
    """Before: a deleted fields.h5 was recreated with zeros for the steps before the
    checkpoint (still listed in fields.xdmf); a truncated one was found at the first
    publication, after every step had run (exit 4).  Now the restart checks fields.h5
    against the field steps the checkpoint lists (their digests in fields.xdmf) first."""
    scene, out = _finished_run(tmp_path)
    fields = out / "fields.h5"
    if damage == "deleted":
        fields.unlink()
    elif damage == "truncated":
        fields.write_bytes(fields.read_bytes()[: fields.stat().st_size // 2])
    else:
        with h5py.File(fields, "r+") as f:
            f["position"][3, 0, 0] += 1e-9
    before = _snapshot(out)
    proc = _restart(scene, out, 0.006)
    assert proc.returncode == 2, proc.stderr
    assert "fields.h5" in proc.stderr and "cannot be continued" in proc.stderr, proc.stderr
    if damage == "one value changed":
        assert "field step 3 is damaged" in proc.stderr
    assert _snapshot(out) == before


def test_history_rows_after_the_checkpoint_may_be_torn_but_not_before(tmp_path):
    """A kill can leave a partial last line or a zero-filled tail (after the checkpoint's
    step: dropped on restart); a blank or broken row before it refuses the restart."""
    scene, out = _finished_run(tmp_path, t_end=0.0045)        # the newest checkpoint: step 45, the last
    history = out / "history.csv"
    text = history.read_text()
    # what a kill after the checkpoint can leave: a partial row 46, a zero-filled tail
    history.write_bytes(text.encode() + b"46,0.0046,1.0,\x00\x00\x00\x00")
    proc = _restart(scene, out, 0.006)
    assert proc.returncode == 0, proc.stderr
    _same_history(_whole(tmp_path, 0.006), read_history(out))
    lines = history.read_text().splitlines()
    history.write_text("\n".join(lines[:5] + [""] + lines[5:]) + "\n")
    proc = _restart(scene, out, 0.007)
    assert proc.returncode == 2 and "line 6 is blank" in proc.stderr, proc.stderr


def test_verify_tells_a_whole_folder_from_a_damaged_one(tmp_path):
    """`ancf-petsc verify`: exit 0 on a finished run; a changed field value or flipped
    checkpoint bytes are named (exit 1); a folder that is none: exit 2."""
    _, out = _finished_run(tmp_path)
    ok = run_cli(["verify", out], check=False)
    assert ok.returncode == 0 and "whole" in ok.stdout, ok.stdout + ok.stderr
    assert "9 field steps" in ok.stdout and "2 checkpoint(s)" in ok.stdout
    with h5py.File(out / "fields.h5", "r+") as f:
        f["displacement"][5, 2, 1] *= 1.0 + 1e-12
    _flip(out / "restart" / _state(out)["checkpoints"][1]["file"], count=1)
    bad = run_cli(["verify", out], check=False)
    assert bad.returncode == 1, bad.stdout + bad.stderr
    assert "field step 5 is damaged" in bad.stderr and "step 35) is damaged" in bad.stderr, bad.stderr
    assert run_cli(["verify", tmp_path / "nothing"], check=False).returncode == 2


# ----------------------------------------------------------------------------- 3. one run per folder
LOCK = ".ancf-petsc.lock"


def test_a_second_run_into_a_folder_in_use_is_refused_at_once(tmp_path):
    """Before: two runs into one --out both exited 0 and the folder mixed them (B's history,
    A's run.json, field steps and checkpoints of both).  Now B is refused (exit 2) while A
    holds the folder, and A's results are whole."""
    scene = tmp_path / "long.toml"
    scene.write_text(scene_text(t_end=0.5, every=50))          # 5000 steps, ~5 s
    out = tmp_path / "out"
    env = {**os.environ, **MPI_ENV}
    a = subprocess.Popen([sys.executable, "-m", "ancf_petsc.cli", "run", str(scene), "--out", str(out), "--quiet"],
                         cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.time() + 120
        while not (out / "history.csv").exists() and time.time() < deadline and a.poll() is None:
            time.sleep(0.05)
        assert (out / LOCK).exists(), "run A never took the folder"
        t0 = time.time()
        b = run_cli(["run", scene, "--out", out, "--quiet", "--set", "analysis.t_end=0.02"], check=False)
        assert b.returncode == 2 and "is in use by another run" in b.stderr, b.stderr
        assert f"pid {a.pid}" in b.stderr
        refused_in = time.time() - t0
    finally:
        _, err = a.communicate(timeout=300)
    assert a.returncode == 0, err
    assert refused_in < 30          # at once: after its imports, no step run (the run takes longer)
    assert not (out / LOCK).exists()
    info = json.loads((out / "run.json").read_text())
    assert info["steps"] == len(read_history(out)["step"]) == 5000
    assert run_cli(["verify", out], check=False).returncode == 0


def test_a_stale_lock_is_recognised_and_a_live_one_named(tmp_path):
    """A lock whose pid is gone (a hard kill) is replaced; one held by a live process of this
    host refuses with its pid; stale .tmp files of our atomic writes are removed."""
    scene, out = _finished_run(tmp_path)
    gone = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    (out / LOCK).write_text(json.dumps({"host": socket.gethostname(), "pid": int(gone.stdout), "since": "then"}))
    (out / "run.json.tmp").write_text("{half")
    (out / "restart" / "checkpoint_99.h5.tmp").write_bytes(b"torn")
    proc = run_cli(["run", scene, "--out", out, "--set", CHECKPOINT_EVERY_FIELD_STEP], check=False)
    assert proc.returncode == 0, proc.stderr
    assert "removed the stale lock" in proc.stderr
    assert not (out / "run.json.tmp").exists() and not (out / "restart" / "checkpoint_99.h5.tmp").exists()
    # a live holder: this test's own process
    (out / LOCK).write_text(json.dumps({"host": socket.gethostname(), "pid": os.getpid(), "since": "now",
                                        "command": "run other.toml"}))
    before = _snapshot(out)
    proc = run_cli(["run", scene, "--out", out, "--quiet"], check=False)
    assert proc.returncode == 2 and f"pid {os.getpid()}" in proc.stderr and "run other.toml" in proc.stderr
    assert _snapshot(out) == before
    proc = _restart(scene, out)
    assert proc.returncode == 2 and "is in use by another run" in proc.stderr
    assert _snapshot(out) == before


def test_a_fresh_run_replaces_an_earlier_one_whole_and_keeps_foreign_files(tmp_path):
    """A fresh run into a folder of another run writes its own run whole: none of the earlier
    run's files (per-rank error logs, checkpoints) remain; files that are not ours are kept."""
    scene, out = _finished_run(tmp_path)
    (out / "error.rank1.log").write_text("old")
    (out / "notes.txt").write_text("mine")
    (out / "restart" / "mine.txt").write_text("mine too")
    run_cli(["run", scene, "--out", out, "--quiet", "--set", "analysis.t_end=0.002"])
    assert not (out / "error.rank1.log").exists()
    assert (out / "notes.txt").read_text() == "mine" and (out / "restart" / "mine.txt").read_text() == "mine too"
    cps = _state(out)["checkpoints"]
    assert [c["step"] for c in cps] == [20]
    assert sorted(p.name for p in (out / "restart").iterdir()) == [cps[0]["file"], "mine.txt", "scene.json",
                                                                   "state.json"]
    assert run_cli(["verify", out], check=False).returncode == 0
