"""Trust, round two (issue 30): a restart reads only what it wrote, checkpoints and field
steps prove their bytes, one run per results folder, refusals leave the folder as it was.

Each test reproduces an attack or a fault that broke the promise before (docs/guide/promises.md): a path planted in restart/state.json, flipped bytes in a checkpoint or in
fields.h5, a deleted or truncated fields.h5, two runs into one folder, a restart of
another scene or with a smaller t_end."""
import json
import re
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


@pytest.mark.serial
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


# ----------------------------------------------------------------------------- 5. signals under mpirun
# Ranks that step like a run (a 20 ms step, the interrupt asked after each) and write what
# stopped them; without MPI_Init (mpi4py.rc.initialize = False), so that any Open MPI's
# mpirun can launch them whatever Open MPI mpi4py was built with.
STEPPER = """
import os, sys, time
import mpi4py
mpi4py.rc.initialize = False
from ancf_petsc.io.interrupt import StepBoundaryInterrupt
out = sys.argv[1]
t0 = time.time()
def provisional(name):
    with open(f"{out}/provisional.{os.getpid()}", "w") as f:
        f.write(name)
stop = StepBoundaryInterrupt(on_signal=provisional).install()
print("watching" if stop.watch_mpirun else "not watching", flush=True)
open(f"{out}/ready.{os.getpid()}", "w").close()
step, how = 0, "after the step"
try:
    while time.time() - t0 < 60 and stop.signal_name is None:
        time.sleep(0.02)
        step += 1
except KeyboardInterrupt:            # the second signal came first: at once
    how = "at the second signal"
t = time.time()
stop.closing = True                  # from here a signal is only noted
with open(f"{out}/stopped.{os.getpid()}.tmp", "w") as f:
    f.write(f"{stop.signal_name}|{step}|{t}|{how}")
os.replace(f"{out}/stopped.{os.getpid()}.tmp", f"{out}/stopped.{os.getpid()}")
# the ranks of a run meet in MPI_Finalize's fence before any exits (rank 0's run.json written);
# these, without MPI, meet on the stopped files: mpirun ending the job sends SIGTERM at once to
# the ranks left when one exits
import glob
deadline = time.time() + 2.0
while len(glob.glob(f"{out}/stopped.[0-9]*[0-9]")) < int(os.environ.get("OMPI_COMM_WORLD_SIZE", "1")) \
        and time.time() < deadline:
    time.sleep(0.005)
sys.exit(0)
"""


def _mpiruns():
    """The mpirun of the Debian Open MPI (4 on Debian 12, 5 on Debian 13) and, where
    scripts/setup installed it, Open MPI 5 from its PyPI wheel (.venv/ompi5)."""
    runs = [("system", "mpirun")]
    ompi5 = ROOT / ".venv" / "ompi5" / "bin" / "mpirun"
    if ompi5.exists():
        runs.append(("Open MPI 5 (PyPI)", str(ompi5)))
    return runs


@pytest.mark.parametrize("which, mpirun", _mpiruns(), ids=[r[0] for r in _mpiruns()])
def test_more_ranks_than_cores_start_under_either_open_mpi(which, mpirun):
    """Issue 32 (Debian 13 ships Open MPI 5): with the project's environment (scripts/env.sh,
    MPI_ENV) both launchers start more ranks than the machine has cores; Open MPI 5 ignores
    Open MPI 4's oversubscription setting and refused ("not enough slots") before its own was
    set too."""
    n = 2 * (os.cpu_count() or 1) + 1
    env = {**os.environ, **MPI_ENV}
    proc = subprocess.run([mpirun, "-n", str(n), "true"], env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, (which, proc.stdout[-2000:], proc.stderr[-2000:])


@pytest.mark.serial
@pytest.mark.parametrize("which, mpirun", _mpiruns(), ids=[r[0] for r in _mpiruns()])
@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
def test_ranks_stop_after_the_step_in_progress_when_mpirun_is_signalled(tmp_path, which, mpirun, sig):
    """Before: under mpirun the ranks saw the user's signal only odls_base_sigkill_timeout
    (10 s) later and ran 731 more steps; a run could end meanwhile and record exit 0.  Now
    a SIGCONT that is not the end of a job-control stop counts: both ranks stop after the
    20 ms step in progress, before SIGTERM (Open MPI 4: 1 s later by its default;
    Open MPI 5: 0.25 s later), and on_signal has recorded the interruption first."""
    import signal as sg
    version = subprocess.run([mpirun, "--version"], capture_output=True, text=True).stdout.splitlines()[0]
    # Open MPI 4's own default grace (1 s, not scripts/env.sh's 3): the ranks stop at the
    # SIGCONT whatever it is (and mpirun returns after 2 s instead of 6)
    env = {**os.environ, **MPI_ENV, "PYTHONPATH": str(ROOT), "OMPI_MCA_odls_base_sigkill_timeout": "1"}
    proc = subprocess.Popen([mpirun, "-n", "2", "--oversubscribe", sys.executable, "-c", STEPPER, str(tmp_path)],
                            cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 60
    while len(list(tmp_path.glob("ready.*"))) < 2 and time.time() < deadline:
        time.sleep(0.05)
    time.sleep(0.6)                                  # both ranks stepping (~30 steps)
    t_signal = time.time()
    proc.send_signal(getattr(sg, sig))
    out, err = proc.communicate(timeout=60)
    assert out.count("watching") == 2 and "not watching" not in out, (version, out, err)
    # both ranks recorded the interruption at mpirun's first word (the record a SIGKILL leaves)
    provisional = sorted(tmp_path.glob("provisional.*"))
    assert len(provisional) == 2 and all(f.read_text() == "SIGCONT from mpirun ending the job"
                                         for f in provisional), (version, out, err)
    stopped = sorted(tmp_path.glob("stopped.[0-9]*[0-9]"))
    grace = 0.25 if "5." in version.split()[-1][:2] else 1.0       # to mpirun's SIGTERM (measured)
    if grace >= 1.0:
        assert len(stopped) == 2, (version, out, err)
    for f in stopped:
        name, step, t, how = f.read_text().split("|")
        assert name == "SIGCONT from mpirun ending the job", (version, name)
        assert int(step) > 10
        if grace >= 1.0:
            # the step in progress (20 ms) and its check, before the SIGTERM 1 s later
            assert how == "after the step" and float(t) - t_signal < 1.0, (version, how, float(t) - t_signal)
        else:
            # Open MPI 5's 0.25 s: after the step, or cut at its SIGTERM on a loaded machine
            assert float(t) - t_signal < 0.5, (version, how, float(t) - t_signal)
    assert proc.returncode != 0            # mpirun reports the job it ended as failed


@pytest.mark.serial
def test_a_job_control_stop_does_not_end_the_run(tmp_path):
    """Ctrl-Z then fg (SIGTSTP, SIGCONT) under mpirun: the SIGCONT after a stop is the job
    going on, not mpirun ending it."""
    import signal as sg
    env = {**os.environ, **MPI_ENV, "PYTHONPATH": str(ROOT), "OMPI_COMM_WORLD_SIZE": "1"}
    proc = subprocess.Popen([sys.executable, "-c", STEPPER, str(tmp_path)], cwd=tmp_path, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(2.0)
    proc.send_signal(sg.SIGTSTP)
    time.sleep(0.5)
    assert not list(tmp_path.glob("stopped.*"))
    proc.send_signal(sg.SIGCONT)
    time.sleep(0.5)
    assert not list(tmp_path.glob("stopped.*")) and proc.poll() is None     # going on after fg
    assert not list(tmp_path.glob("provisional.*"))
    proc.send_signal(sg.SIGTERM)
    proc.communicate(timeout=30)
    (f,) = tmp_path.glob("stopped.[0-9]*[0-9]")
    assert f.read_text().split("|")[0] == "SIGTERM"


# ----------------------------------------------------------------------------- 6. bad input: exit 2, the cause named
RUNS = ROOT / "runs"
SZE = RUNS / "sze_3_1_end_shear.toml"
PENDULUM_SCENE = RUNS / "li2021_5_4_pendulum_elastic.toml"

# (scene, --set overrides, command-line PETSc options, the message's pattern); each ended in
# exit 4 or 1 (a PETSc error code, a Python exception) or was accepted, before
BAD_OPTIONS = {
    "-snes_type nosuch": (SZE, [], {"snes_type": "nosuch"}, r"-snes_type nosuch: not a snes type"),
    "-ksp_type nosuch": (SZE, [], {"ksp_type": "nosuch"}, r"-ksp_type nosuch: not a ksp type"),
    "-snes_linesearch_type nosuch": (SZE, [], {"snes_linesearch_type": "nosuch"},
                                     r"-snes_linesearch_type nosuch: not a snes linesearch type"),
    "-pc_factor_mat_solver_type nosuch": (SZE, [], {"pc_factor_mat_solver_type": "nosuch"},
                                          r"-pc_factor_mat_solver_type nosuch: not a pc factor mat solver type"),
    "-pc_factor_mat_solver_type pastix (not built)": (SZE, [], {"pc_factor_mat_solver_type": "pastix"},
                                                      r"-pc_factor_mat_solver_type pastix: not a"),
    "-ts_type nosuch": (PENDULUM_SCENE, ['analysis.integrator="alpha2"'], {"ts_type": "nosuch"},
                        r"-ts_type nosuch: not a ts type"),
    "-snes_rtol nan": (SZE, [], {"snes_rtol": "nan"}, r"-snes_rtol nan: must be a finite number"),
    "-ksp_rtol -1": (SZE, [], {"ksp_rtol": "-1"}, r"-ksp_rtol -1: must be >= 0"),
    "[petsc] ksp_type": (SZE, ['petsc.ksp_type="nosuch"'], {}, r"^sze_3_1_end_shear\.toml: petsc\.ksp_type = "
                                                               r"'nosuch': not a ksp type"),
    "[petsc] snes_rtol 'nan'": (SZE, ['petsc.snes_rtol="nan"'], {}, r"petsc\.snes_rtol = 'nan': must be a finite"),
    "dt = 1e-300": (PENDULUM_SCENE, ["analysis.dt=1e-300"], {}, r"analysis\.dt: t_end / dt = 0\.5 / 1e-300 = 5e\+299 "
                                                                r"steps, at least .* years"),
    "dt = 1e-12": (PENDULUM_SCENE, ["analysis.dt=1e-12"], {}, r"analysis\.dt: .* = 5e\+11 steps, at least 2\d\.\d "
                                                              r"years of stepping for 1089 coordinates"),
    "2^31 steps": (SZE, ["analysis.steps=2147483648"], {}, r"analysis\.steps: 2\.15e\+09 steps"),
    "lengths.5": (SZE, ["body.strip.lengths.5=5.0"], {}, r"--set body\.strip\.lengths\.5: '5' is not an index of a "
                                                         r"list of 2"),
    "a --set value over two lines": (SZE, ["analysis.steps=2\ndivisions = 3"], {},
                                     r"--set analysis\.steps: the value .* spans several lines"),
    "ramp(1e400)": (PENDULUM_SCENE, ['load.0.time_function="ramp(1e400)"'], {},
                    r"load\[0\]\.time_function: must be .* 0 < T <= 1e\+15, got 'ramp\(1e400\)'"),
}


@pytest.mark.parametrize("case", BAD_OPTIONS)
def test_bad_options_and_values_are_refused_by_name_before_anything_is_written(tmp_path, case, petsc_options):
    """In-process, the command line's code path (runner.run under the options the command
    line would set): one of the input errors (exit 2), naming the option or key, and no
    results folder."""
    from ancf_petsc import runner
    from ancf_petsc.solvers.options import OptionsScope
    scene, sets, options, pattern = BAD_OPTIONS[case]
    out = tmp_path / "out"
    with OptionsScope() as scope, pytest.raises(runner.INPUT_ERRORS) as err:
        scope.override(options)
        runner.run(scene, out_dir=out, overrides=sets, quiet=True)
    assert re.search(pattern, str(err.value)), str(err.value)
    assert not out.exists()


def test_a_list_entry_is_set_by_its_index(tmp_path):
    """--set body.strip.lengths.0=5.0 (before: a TypeError, exit 4) sets the first length."""
    from ancf_petsc.io.scene import load_scene
    scene, _ = load_scene(SZE, ["body.strip.lengths.0=5.0"])
    assert scene["body"][0]["lengths"] == [5.0, 1.0]


def _scene_file(tmp_path, data):
    path = tmp_path / "bad.toml"
    path.write_bytes(data)
    return path


BAD_FILES = {
    "binary": (b"\xff\xfe\x00\x01binary", r"bad\.toml: not a text file in UTF-8 .*: byte 0xff at position 0"),
    "Latin-1": ('title = "Stahlblech für Prüfung"\n'.encode("latin-1"), r"not a text file in UTF-8 .* byte 0xfc"),
    "NUL inside": (b'title = "a"\n\x00\x00', r"bad\.toml: not a text file \(a NUL character at position 12\)"),
    "nested 3000 deep": (("a = " + "[" * 3000 + "]" * 3000 + "\n").encode(),
                         r"bad\.toml: tables or lists nested deeper than 32 levels"),
    "nested tables 100 deep": (("x = " + "{ a = " * 100 + "1" + " }" * 100 + "\n").encode(),
                               r"bad\.toml: tables or lists nested deeper than 32 levels"),
}


@pytest.mark.parametrize("case", BAD_FILES)
def test_unreadable_scene_files_are_refused_by_cause(tmp_path, case, petsc_options):
    """Before: UnicodeDecodeError, RecursionError (exit 4)."""
    from ancf_petsc import runner
    data, pattern = BAD_FILES[case]
    with pytest.raises(runner.INPUT_ERRORS) as err:
        runner.prepare(_scene_file(tmp_path, data))
    assert re.search(pattern, str(err.value)), str(err.value)


ROOF_GRID = RUNS / "sze_3_8_hinged_roof_grid.toml"


@pytest.mark.parametrize("damage", ["empty", "garbage", "truncated", "coordinates of 1e16"])
def test_a_damaged_points_file_is_refused_by_name(tmp_path, damage, petsc_options):
    """Before: meshio printed its own error and exited 1; coordinates beyond the scenes'
    1e15 bound were accepted."""
    import meshio
    from ancf_petsc import runner
    text = ROOF_GRID.read_text()
    points = tmp_path / "points.vtu"
    good = (RUNS / "data" / "sze_3_8_roof_points_9x9.vtu").read_bytes()
    if damage == "empty":
        points.write_bytes(b"")
    elif damage == "garbage":
        points.write_bytes(b"not a mesh\n" * 10)
    elif damage == "truncated":
        points.write_bytes(good[: len(good) // 2])
    else:
        mesh = meshio.read(RUNS / "data" / "sze_3_8_roof_points_9x9.vtu")
        mesh.points[3, 0] = 1e16
        meshio.write(points, mesh)
    scene = tmp_path / "roof.toml"
    scene.write_text(re.sub(r'points = "[^"]*"', 'points = "points.vtu"', text))
    with pytest.raises(runner.INPUT_ERRORS) as err:
        runner.prepare(scene)
    message = str(err.value)
    assert "body.roof.points" in message and "points.vtu" in message, message
    if damage == "coordinates of 1e16":
        assert "magnitude above 1e+15" in message


def test_many_small_bodies_count_in_the_memory_estimate(tmp_path):
    """Before: 20 000 one-element bodies passed the estimate and reached 24.4 GB.  Each body
    now counts model.PER_BODY_BYTES (1.5 MiB; measured 0.41 MiB a body at 200-800 bodies,
    1.2 MiB at 20 000): refused on a machine with 24 GiB."""
    from ancf_petsc.io.scene import validate
    from ancf_petsc.model import ModelError, check_memory
    raw = {"material": {"m": {"E": 1e9, "nu": 0.3}},
           "body": [{"name": f"b{i}", "surface": "rectangle", "lengths": [1.0, 1.0], "origin": [2.0 * i, 0.0, 0.0],
                     "divisions": [1, 1], "thickness": 0.01, "material": "m"} for i in range(20000)]}
    scene = validate(raw, "bodies.toml")
    with pytest.raises(ModelError, match=r"bodies\.toml: 20000 bodies \(body\.b0\.divisions = \[1, 1\].*\): the mesh "
                                         r"needs about [3-4]\d GiB"):
        check_memory(scene, "bodies.toml", available=24 * 2**30)
    check_memory(validate({**raw, "body": raw["body"][:200]}, "bodies.toml"), "bodies.toml", available=24 * 2**30)


def test_the_command_line_names_a_bad_option_in_one_line(tmp_path):
    """exit 2, one line on stderr naming the option, no PETSc 'options left' dump, nothing
    written (before: PETSc error 86 after the folder was made, exit 4)."""
    out = tmp_path / "o"
    proc = run_cli(["run", SZE, "--out", out, "--quiet", "-ksp_type", "nosuch"], check=False)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.strip().splitlines() == ["ancf-petsc: error: -ksp_type nosuch: not a ksp type this PETSc build "
                                                "knows (PETSc 3.26.1; -help lists them)"], proc.stderr
    assert "WARNING" not in proc.stdout and not out.exists()


@pytest.mark.serial
def test_a_signal_during_start_up_is_one_line(tmp_path):
    """Before: SIGINT in the first ~0.6 s (imports) gave a KeyboardInterrupt traceback."""
    import signal as sg
    out = tmp_path / "o"
    env = {**os.environ, **MPI_ENV}
    proc = subprocess.Popen([sys.executable, "-m", "ancf_petsc.cli", "run", str(SZE), "--out", str(out), "--quiet"],
                            cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(0.4)
    proc.send_signal(sg.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert "Traceback" not in err, err
    if proc.returncode == 130:          # the signal landed before the run began (it does at 0.4 s here)
        assert err.strip() == ("ancf-petsc: stopped by SIGINT outside the steps of a run (before it began: nothing "
                               "written)")
        assert not out.exists()
    else:                               # a very fast machine: inside the run, exit 3 recorded
        assert proc.returncode == 3 and "interrupted" in json.loads((out / "run.json").read_text())["reason"]


# ----------------------------------------------------------------------------- 4. records that survive a full disk
@pytest.fixture
def small_disk(tmp_path):
    """A 1.2 MB file system (tmpfs); skipped where this process may not mount one."""
    mnt = tmp_path / "disk"
    mnt.mkdir()
    proc = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=1200k", "tmpfs", str(mnt)], capture_output=True,
                          text=True)
    if proc.returncode != 0:
        pytest.skip(f"cannot mount a small tmpfs here ({proc.stderr.strip()})")
    try:
        yield mnt
    finally:
        subprocess.run(["umount", "-l", str(mnt)], capture_output=True)


@pytest.mark.parametrize("ranks", [1, 2])
def test_a_full_disk_ends_with_a_record_and_one_line(tmp_path, small_disk, ranks):
    """Before: exit 4 with no run.json, an empty error.log, a leftover fields.xdmf.tmp and
    63-134 lines of PETSc/HDF5 dumps.  Now the run stops (exit 3) at the write that
    failed, run.json says which file and that the disk is full (written into the space
    kept back), one line on stderr, no temporaries, and what was written before is whole
    (ancf-petsc verify)."""
    scene = tmp_path / "long.toml"
    scene.write_text(scene_text(t_end=0.5, every=5))
    out = small_disk / "run"
    proc = run_cli(["run", scene, "--out", out, "--quiet", "--set", "output.flush_interval=0",
                    "--set", CHECKPOINT_EVERY_FIELD_STEP], ranks=ranks, check=False)
    ours = [ln for ln in proc.stderr.splitlines() if ln.startswith("ancf-petsc")]
    assert len(ours) == 1 and ours[0].startswith("ancf-petsc: the analysis stopped early: cannot write "), proc.stderr
    assert "is full" in ours[0]
    if ranks == 1:
        assert proc.returncode == 3 and proc.stderr.strip() == ours[0], proc.stderr
    for noise in ("HDF5-DIAG", "PETSc", "Traceback", "[0]"):
        assert noise not in proc.stderr + proc.stdout, noise
    info = json.loads((out / "run.json").read_text())
    assert info["exit_status"] == 3 and not info["finished"] and "is full" in info["reason"], info
    leftovers = [p.name for p in out.rglob("*") if p.name.endswith(".tmp") or p.name.startswith(".ancf-petsc")]
    assert not leftovers, leftovers
    check = run_cli(["verify", out], check=False)
    assert check.returncode == 0, check.stdout + check.stderr
    assert len(read_history(out)["step"]) > 100


def test_a_file_size_limit_ends_with_a_record_and_one_line(tmp_path):
    """The same under `ulimit -f` (EFBIG; no mount needed): exit 3 naming the limit, run.json,
    verify whole.  Before: run.json said exit 3, then HDF5 crashed closing the failed file at
    MPI_Finalize (SIGSEGV); the process now ends without finalising (run_record.OutputStopped)."""
    import resource
    scene = tmp_path / "long.toml"
    scene.write_text(scene_text(t_end=0.5, every=5))
    out = tmp_path / "run"

    def limit():
        resource.setrlimit(resource.RLIMIT_FSIZE, (300_000, 300_000))
    proc = subprocess.run([sys.executable, "-m", "ancf_petsc.cli", "run", str(scene), "--out", str(out), "--quiet",
                           "--set", "output.flush_interval=0", "--set", CHECKPOINT_EVERY_FIELD_STEP],
                          cwd=ROOT, env={**os.environ, **MPI_ENV}, preexec_fn=limit, capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 3, (proc.returncode, proc.stderr[-2000:])
    assert proc.stderr.strip().startswith("ancf-petsc: the analysis stopped early: cannot write "), proc.stderr
    assert "file-size limit (ulimit -f: 300000 bytes)" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    info = json.loads((out / "run.json").read_text())
    assert info["exit_status"] == 3 and "file-size limit" in info["reason"]
    check = run_cli(["verify", out], check=False)
    assert check.returncode == 0, check.stdout + check.stderr
