import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
REFS = ROOT / "tests" / "data" / "refs"     # copies of the published tables, with sources (README there)
RUNS = ROOT / "runs"

MPI_ENV = {"OMPI_ALLOW_RUN_AS_ROOT": "1", "OMPI_ALLOW_RUN_AS_ROOT_CONFIRM": "1",
           "OMPI_MCA_rmaps_base_oversubscribe": "1", "OMP_NUM_THREADS": "1",
           # Open MPI 5 (PRRTE) reads oversubscription from here, and ignores the name above
           "PRTE_MCA_rmaps_default_mapping_policy": ":oversubscribe",
           "OPENBLAS_NUM_THREADS": "1",    # as the CLI sets (cli.py): runs made here are the users' runs
           "OMPI_MCA_btl_vader_single_copy_mechanism": "none",
           "OMPI_MCA_pml": "ob1",           # as scripts/env.sh: one node, no transport probing
           "OMPI_MCA_odls_base_sigkill_timeout": "3"}    # as scripts/env.sh: time for a clean Ctrl-C


def run_cli(args, ranks=1, check=True, timeout=600):
    """Run `ancf-petsc ARGS` in a subprocess (under mpirun for ranks > 1)."""
    return run_python(["-m", "ancf_petsc.cli", *map(str, args)], ranks, check, timeout)


def run_python(args, ranks=1, check=True, timeout=600):
    """Run `python ARGS` in a subprocess (under mpirun for ranks > 1)."""
    cmd = [sys.executable, *map(str, args)]
    if ranks > 1:
        cmd = ["mpirun", "-n", str(ranks), *cmd]
    env = {**os.environ, **MPI_ENV}
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=ROOT, timeout=timeout)
    if check and proc.returncode != 0:
        raise AssertionError(f"{' '.join(cmd)} failed ({proc.returncode}):\n{proc.stdout}\n{proc.stderr}")
    return proc


def read_history(out_dir, start=False):
    """history.csv as {column: array}; start: with row 0 (the state before the first step,
    which every run writes: tests/test_outputs.py holds it), else from step 1."""
    from ancf_petsc.plot import read_history as rh
    h = rh(out_dir)
    if start or "step" not in h or not len(h["step"]) or h["step"][0] != 0:
        return h
    return {k: v[1:] for k, v in h.items()}


FREE_BODY = ROOT / "tests" / "data" / "scenes" / "free_rigid_body.toml"


def free_body(I=(1.0, 2.0, 2.5), w0=(2.0, 0.0, 1.0), dt=1e-3, t_end=5.0, rho=0.8, integrator="generalized-alpha",
              every=1000):
    """The text of tests/data/scenes/free_rigid_body.toml with these values (principal
    moments I, initial angular velocity w0, the analysis and output.every)."""
    import tomllib
    import tomli_w
    raw = tomllib.loads(FREE_BODY.read_text())
    body = raw["body"][0]
    body["inertia"] = [[I[0], 0, 0], [0, I[1], 0], [0, 0, I[2]]]
    body["angular_velocity"] = list(w0)
    raw["analysis"].update(dt=dt, t_end=t_end, rho_inf=rho, integrator=integrator)
    raw["output"]["every"] = every
    return tomli_w.dumps(raw)


def reference_table(name):
    return np.loadtxt(REFS / name, delimiter=",", skiprows=2)


@pytest.fixture
def cli():
    return run_cli


@pytest.fixture
def petsc_options():
    """The in-process PETSc options database, restored after the test (tests that run
    solvers in-process set options; they must not leak into the next test)."""
    from petsc4py import PETSc
    opts = PETSc.Options()
    before = opts.getAll()
    yield opts
    after = opts.getAll()
    for k in after:
        if k not in before:
            opts.delValue(k)
    for k, v in before.items():
        opts.setValue(k, v)
