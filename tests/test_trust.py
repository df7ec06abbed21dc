"""The promises of docs/guide/promises.md: a clone that tests green anywhere, run.json
that tells the truth on every exit path, input holes closed, checkpoints that survive a
change of rank count and a hard kill."""
import json
import os
import re
import shutil
import signal
import subprocess
import sys

import h5py
import numpy as np
import pytest

from conftest import MPI_ENV, ROOT, RUNS, read_history, run_cli

SZE = RUNS / "sze_3_1_end_shear.toml"


# ----------------------------------------------------------------------------- 1. a clone anywhere
def test_a_copy_of_the_clone_elsewhere_finds_its_reference_tables(tmp_path):
    """The tracked files copied to a folder with no ../shared beside it: every reference
    table a test names loads there, and a reference test passes there (run by pytest in
    the copy, importing the installed package so that Numba's cache is reused)."""
    files = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True)
    if files.returncode != 0:
        pytest.skip("not a git checkout")
    clone = tmp_path / "deep" / "clone"
    for f in files.stdout.split():
        if (ROOT / f).is_file():
            (clone / f).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / f, clone / f)
    assert not (clone.parent.parent / "shared").exists()
    names = sorted({m for p in (ROOT / "tests").glob("*.py")
                    for m in re.findall(r'reference_table\("([^"]+)"\)', p.read_text())})
    assert len(names) >= 4, names
    check = ("import sys; sys.path.insert(0, 'tests'); import conftest; "
             f"[conftest.reference_table(n) for n in {names!r}]; print('ok')")
    env = {**os.environ, **MPI_ENV}
    proc = subprocess.run([sys.executable, "-P", "-c", check], cwd=clone, capture_output=True, text=True, env=env)
    assert proc.returncode == 0 and "ok" in proc.stdout, proc.stderr
    proc = subprocess.run([sys.executable, "-P", "-m", "pytest", "-q", "-p", "no:cacheprovider",
                           "tests/test_j2_material.py"], cwd=clone, capture_output=True, text=True, env=env)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    # nothing in the repository points outside it
    for folder in ("ancf_petsc", "tests", "scripts"):
        for p in (ROOT / folder).rglob("*"):
            if p.is_file() and p.suffix in ("", ".py", ".sh") and p.name != "test_trust.py":
                assert "../shared" not in p.read_text(errors="ignore"), p


# ----------------------------------------------------------------------------- 2. run.json on every exit path
def _info(out):
    return json.loads((out / "run.json").read_text())


def test_success_is_recorded_with_exit_0(tmp_path):
    out = tmp_path / "o"
    proc = run_cli(["run", SZE, "--out", out, "--quiet", "--set", "analysis.steps=2",
                    "--set", "body.strip.divisions=[4,1]"], check=False)
    assert proc.returncode == 0, proc.stderr
    info = _info(out)
    assert info["converged"] and info["finished"] and info["exit_status"] == 0
    assert info["reason"] == "reached the end of the analysis"


def test_a_step_that_cannot_converge_exits_3_and_says_so(tmp_path):
    """Two Newton iterations allowed and no cut-back: the first step fails (exit 3), run.json
    says converged = false with the solver's reason, the reference state is kept."""
    out = tmp_path / "o"
    proc = run_cli(["run", SZE, "--out", out, "--quiet", "--set", "analysis.steps=1",
                    "--set", "analysis.max_iterations=2", "--set", "analysis.max_cutbacks=0"], check=False)
    assert proc.returncode == 3, proc.stderr
    info = _info(out)
    assert not info["converged"] and not info["finished"] and info["exit_status"] == 3
    assert "stopped early" in proc.stderr and info["reason"] in proc.stderr
    with h5py.File(out / "fields.h5") as f:
        assert f["position"].shape[0] == 1


def test_an_unexpected_error_is_recorded_as_a_failure_with_exit_4(tmp_path, monkeypatch, petsc_options):
    """A crash in the middle of a run (here a probe that raises) never records success:
    run.json says converged = false with the error, the traceback is in error.log, and the
    command line prints one line and exits 4."""
    from ancf_petsc import cli, probes

    def broken(self, *a, **k):
        raise RuntimeError("probe exploded")
    monkeypatch.setattr(probes.Probes, "values", broken)
    out = tmp_path / "o"
    status = cli.main(["run", str(SZE), "--out", str(out), "--quiet", "--set", "analysis.steps=2",
                       "--set", "body.strip.divisions=[4,1]"])
    assert status == 4
    info = _info(out)
    assert not info["converged"] and info["exit_status"] == 4
    assert info["reason"] == "internal error: RuntimeError: probe exploded"
    log = (out / "error.log").read_text()
    assert "Traceback" in log and "probe exploded" in log and "broken" in log


def test_an_interrupted_run_is_not_a_success(tmp_path, petsc_options):
    """step_limit (the Python API's first-step runs) stops after the asked steps: run.json
    says converged (each step did) but not finished."""
    from ancf_petsc import runner
    out = tmp_path / "o"
    runner.run(SZE, out_dir=out, quiet=True, step_limit=1, overrides=["body.strip.divisions=[4,1]"])
    info = _info(out)
    assert info["converged"] and not info["finished"] and info["steps"] == 1
    assert len(read_history(out)["step"]) == 1


# ----------------------------------------------------------------------------- 3. input holes
PENDULUM = (RUNS / "li2021_5_4_pendulum_elastic.toml").read_text()
HOLES = {
    "ramp(0)": (PENDULUM.replace("value = [0.0, 0.0, -9.81]", 'value = [0.0, 0.0, -9.81]\ntime_function = "ramp(0)"'),
                r"load\[0\]\.time_function: .* with 0 < T <= 1e\+15, got 'ramp\(0\)'"),
    "smooth(0.0)": (PENDULUM.replace("value = [0.0, 0.0, -9.81]",
                                     'value = [0.0, 0.0, -9.81]\ntime_function = "smooth(0.0)"'),
                    r"load\[0\]\.time_function: .* with 0 < T <= 1e\+15"),
    "pulse(0e0)": (PENDULUM.replace("value = [0.0, 0.0, -9.81]",
                                    'value = [0.0, 0.0, -9.81]\ntime_function = "pulse(0e0)"'),
                   r"load\[0\]\.time_function: .* with 0 < T <= 1e\+15"),
    "one layer": (PENDULUM.replace("thickness_points = 0 ", "thickness_points = 1 "),
                  r"body\.plate\.thickness_points: 1 point through the thickness .* no bending stiffness"),
    # top-level keys go before the first table; the scene's own [material.*] tables removed
    "material = 5": ("material = 5\n" + re.sub(r"\[material\.\w+\]\n(.*\n)*?\n", "", PENDULUM), None),
    "petsc = 5": ("petsc = 5\n" + PENDULUM, None),
    "petsc nan": (PENDULUM + "\n[petsc]\nsnes_rtol = nan\n", r"petsc\.snes_rtol: must be a finite number"),
    "huge mesh": (PENDULUM.replace("divisions = [10, 10]", "divisions = [4000, 4000]"),
                  r"body\.plate\.divisions = \[4000, 4000\]: the mesh needs about .* GiB \(estimate\) but"),
}


@pytest.mark.parametrize("case", HOLES)
def test_impossible_input_is_refused_by_name(tmp_path, case, petsc_options):
    """Each hole: a scene error naming the key, before anything is written (in-process:
    the same code path as the command line's exit 2)."""
    from ancf_petsc import runner
    text, pattern = HOLES[case]
    scene = tmp_path / "bad.toml"
    scene.write_text(text)
    out = tmp_path / "out"
    with pytest.raises(runner.INPUT_ERRORS) as err:
        runner.run(scene, out_dir=out, quiet=True)
    message = str(err.value)
    assert message.startswith("bad.toml: "), message
    if pattern is None:      # a top-level table given as a number
        key = case.split(" ")[0]
        pattern = rf"^bad\.toml: {key}: must be a table, got 5"
    assert re.search(pattern, message), message
    assert not out.exists()


PEAK_RSS = """
import sys
from ancf_petsc import runner

def status(key):
    with open("/proc/self/status") as f:
        return next(int(line.split()[1]) * 1024 for line in f if line.startswith(key))

scene, out, n = sys.argv[1], sys.argv[2], sys.argv[3]
# a 4x4 run first: the libraries, the compiled kernels (loaded or compiled anew: Numba's
# compiler peaks at ~0.1 GiB) and PETSc's setup are then in place
runner.run(scene, out_dir=out + "/warm", quiet=True, step_limit=1, overrides=["body.cyl.divisions=[4,4]"])
with open("/proc/self/clear_refs", "w") as f:
    f.write("5")                      # reset the peak resident size (VmHWM) to the current one
base = status("VmRSS:")
runner.run(scene, out_dir=out + "/run", quiet=True, step_limit=1, overrides=[f"body.cyl.divisions=[{n},{n}]"])
print(status("VmHWM:") - base)
"""


def test_memory_estimate_is_an_upper_bound_of_the_right_order(tmp_path):
    """The §5.2 cylinder 48x48, first increment on 1 rank: the peak resident memory of the
    run above what the process held after a 4x4 run of the same scene (libraries, compiled
    kernels: their size depends on whether Numba's cache was warm, hence the warm-up in the
    same process) is what the mesh costs (seen 0.22 GiB, 0.9 GiB at 96x96); the estimate must
    not be below it (it refuses meshes that cannot fit) nor more than 3 times above it (it
    must not refuse meshes that fit; seen 1.7x)."""
    from ancf_petsc.io.scene import load_scene
    from ancf_petsc.model import estimated_memory
    scene = RUNS / "li2021_5_2_pinched_cylinder.toml"
    proc = subprocess.run([sys.executable, "-c", PEAK_RSS, str(scene), str(tmp_path), "48"], capture_output=True,
                          text=True, cwd=ROOT, env={**os.environ, **MPI_ENV})
    assert proc.returncode == 0, proc.stderr
    needed = int(proc.stdout.split()[-1])
    estimate = estimated_memory(load_scene(scene, ["body.cyl.divisions=[48,48]"])[0])
    assert needed <= estimate <= 3 * needed, (needed / 2**30, estimate / 2**30)


# ----------------------------------------------------------------------------- 4./5. checkpoints
from test_joints import RESTART_CASE, scene_text, whole_and_continued  # noqa: E402


# A run that SIGKILLs itself in the middle of a step: the residual evaluation number N
# (counted from the first) kills the process, so the kill lands inside a Newton iteration
# at a known point every time, never between a step's writes (a kill at a random moment
# can land anywhere; see docs/guide/promises.md for the one window this leaves).
KILLER = """
import os, signal, sys
from ancf_petsc.assembly import assembler
calls = [0]
residual = assembler.Assembler.residual
def killing_residual(self, *args, **kw):
    calls[0] += 1
    if calls[0] == int(os.environ["ANCF_KILL_AT_RESIDUAL"]):
        os.kill(os.getpid(), signal.SIGKILL)
    return residual(self, *args, **kw)
assembler.Assembler.residual = killing_residual
from ancf_petsc.cli import main
sys.exit(main(sys.argv[1:]))
"""


def _killed_run(scene, out, at_residual, sets=("output.checkpoint_interval=0",)):
    """Run `scene` under KILLER to its residual number at_residual; sets: --set values (by
    default a checkpoint at every field step)."""
    cmd = [sys.executable, "-c", KILLER, "run", str(scene), "--out", str(out), "--quiet",
           *[x for v in sets for x in ("--set", v)]]
    env = {**os.environ, **MPI_ENV, "ANCF_KILL_AT_RESIDUAL": str(at_residual)}
    proc = subprocess.run(cmd, env=env, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == -signal.SIGKILL, proc.stderr


def _checkpoints(out):
    return json.loads((out / "restart" / "state.json").read_text())["checkpoints"]


def test_a_hard_kill_leaves_readable_results_and_a_checkpoint_to_continue(tmp_path):
    """kill -9 in the middle of a step of an elasto-plastic run: history.csv holds only whole rows,
    fields.h5 opens and holds every field step that fields.xdmf lists (at most one more:
    a kill between the two writes), and --restart continues from the newest checkpoint; a
    torn newest checkpoint (here: truncated) is detected and the previous one is used,
    and the continued run equals an uninterrupted one (1e-12 relative: the same ranks)."""
    kw = RESTART_CASE
    scene = tmp_path / "long.toml"
    scene.write_text(scene_text(t_end=10.0, **kw))
    out = tmp_path / "out"
    _killed_run(scene, out, at_residual=450)        # ~3 residuals a step: inside step ~130 (past first yield)
    lines = (out / "history.csv").read_text().splitlines()
    assert all(len(line.split(",")) == len(lines[0].split(",")) for line in lines)
    rows = len(lines) - 1
    with h5py.File(out / "fields.h5", "r") as f:
        pos = f["position"][()]
    listed = (out / "fields.xdmf").read_text().count("<Time ")
    assert np.isfinite(pos).all() and listed in (pos.shape[0], pos.shape[0] - 1)
    assert pos.shape[0] - 1 in (rows // 10, rows // 10 + 1)
    cps = _checkpoints(out)
    assert len(cps) == 2 and cps[0]["step"] == cps[1]["step"] + 10
    # tear the newest checkpoint: --restart says so and falls back to the previous one
    newest = out / "restart" / cps[0]["file"]
    newest.write_bytes(newest.read_bytes()[:1000])
    t_end = cps[1]["time"] + 0.004
    proc = run_cli(["run", scene, "--restart", out, "--set", f"analysis.t_end={t_end!r}"])
    assert f"skipping the checkpoint of step {cps[0]['step']}" in proc.stdout + proc.stderr
    whole = tmp_path / "whole.toml"
    whole.write_text(scene_text(t_end=t_end, **kw))
    run_cli(["run", whole, "--out", tmp_path / "whole", "--quiet"])
    a, b = read_history(tmp_path / "whole"), read_history(out)
    assert len(a["step"]) == len(b["step"]) and b["wp"][-1] > 0
    for k in a:
        assert np.abs(a[k] - b[k]).max() <= 1e-12 * max(np.abs(a[k]).max(), 1e-300), k


@pytest.mark.parametrize("ranks", [(2, 1), (1, 2)], ids=["2 to 1 ranks", "1 to 2 ranks"])
def test_a_checkpoint_continues_on_another_number_of_ranks(tmp_path, ranks):
    """An elasto-plastic pendulum run to 0.01 s on one rank count and continued to 0.02 s on
    the other equals the run to 0.02 s in one go on the first count to what 1 and 2 ranks
    agree to anyway (test_joints: the sums over elements change order with the partition)."""
    a, b = whole_and_continued(tmp_path, ranks)
    assert len(a["step"]) == len(b["step"]) == 101 and a["wp"][-1] > 0          # row 0 and 100 steps
    assert np.array_equal(a["time"], b["time"])
    # the columns and tolerances of test_joints' 1-vs-2-rank comparison (the held pin's
    # columns are round-off, ~1e-29, and iteration counts at the round-off floor vary)
    for name, tol in (("tip_z", 1e-10), ("tip_vz", 1e-10), ("ek", 1e-10), ("wp", 1e-9), ("fz", 1e-9)):
        assert np.abs(a[name] - b[name]).max() <= tol * np.abs(a[name]).max(), name
    assert json.loads((tmp_path / "part" / "run.json").read_text())["ranks"] == ranks[1]


def test_alpha2_continues_from_its_checkpoint(tmp_path):
    """TSALPHA2 checkpoints its [q; μ] and rates: continued from t = 0.01 s to 0.02 s it
    follows the uninterrupted run.  TS restarts its own start-up (it re-estimates the
    acceleration), so the agreement is the method's accuracy at this dt, not round-off:
    the tip within 1 % of its range (the dt = 2e-4 run against a 5e-5 one differs by ~2 %)."""
    a, b = whole_and_continued(tmp_path, integrator="alpha2")
    assert len(a["step"]) == len(b["step"]) == 101                              # row 0 and 100 steps
    assert np.array_equal(a["time"], b["time"])
    assert np.abs(a["tip_z"] - b["tip_z"]).max() <= 0.01 * np.abs(a["tip_z"]).max()


def test_a_new_run_never_inherits_the_checkpoints_of_an_earlier_one(tmp_path):
    """A run into a folder that holds an earlier run's checkpoints starts a fresh restart/:
    its state.json lists only its own (a torn newest checkpoint must never fall back to a
    checkpoint of another run)."""
    scene = tmp_path / "p.toml"
    scene.write_text(scene_text(t_end=0.004, every=5))
    out = tmp_path / "out"
    run_cli(["run", scene, "--out", out, "--quiet", "--set", "output.checkpoint_interval=0"])
    assert len(_checkpoints(out)) == 2
    run_cli(["run", scene, "--out", out, "--quiet", "--set", "analysis.t_end=0.002"])      # one, at its end
    cps = _checkpoints(out)
    assert len(cps) == 1 and cps[0]["step"] == 20
    assert sorted(p.name for p in (out / "restart").iterdir()) == [cps[0]["file"], "scene.json", "state.json"]
