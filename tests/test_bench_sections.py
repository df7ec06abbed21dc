"""Every benchmark section runs end to end at its tiny setting (`--tiny`: the section's
smallest cases, every run stopped after two steps) and writes its stamped page: a check of
the harness and the sections' code, not of their figures (those are scripts/bench's)."""
import os
import subprocess
import sys

import pytest

from ancf_petsc.bench.registry import load_sections
from conftest import MPI_ENV, ROOT

SECTIONS = sorted(load_sections())


@pytest.mark.parametrize("name", SECTIONS)
def test_section_runs_at_its_tiny_setting(name, tmp_path):
    extra = ["--baseline", "HEAD"] if name == "compare" else []
    env = {**os.environ, **MPI_ENV}
    env.pop("ANCF_BENCH_INVOCATION", None)
    proc = subprocess.run([sys.executable, "-m", "ancf_petsc.bench", name, "--tiny", "--out", str(tmp_path / "bench"),
                           "--figures", str(tmp_path / "figures"), *extra],
                          cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, f"{name}: exit {proc.returncode}\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
    page = (tmp_path / "bench" / f"{name}.md").read_text()
    lines = page.splitlines()
    assert lines[0].startswith("#") and f"scripts/bench {name}" in lines[0]
    assert lines[2].startswith("_") and "commit " in lines[2] and f"`{name} --tiny" in lines[2]
    assert "|---|" in page or name == "peers"        # a table (peers: absent unless installed)
