"""Every benchmark section runs end to end at its tiny setting (`--tiny`: the section's
smallest cases, every run stopped after its first step) and writes its stamped page: a check of
the harness and the sections' code, not of their figures (those are scripts/bench's).

The sections run two at a time (this machine's two cores), started when the first of these
tests asks for them; each test then waits for its own section."""
import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor

import pytest

from ancf_petsc.bench.registry import load_sections
from conftest import MPI_ENV, ROOT

SECTIONS = sorted(load_sections())


def _run_section(name, folder):
    extra = ["--baseline", "HEAD"] if name == "compare" else []
    env = {**os.environ, **MPI_ENV}
    env.pop("ANCF_BENCH_INVOCATION", None)
    return subprocess.run([sys.executable, "-m", "ancf_petsc.bench", name, "--tiny", "--out", str(folder / "bench"),
                           "--figures", str(folder / "figures"), *extra],
                          cwd=ROOT, env=env, capture_output=True, text=True, timeout=900)


@pytest.fixture(scope="module")
def tiny_runs(request, tmp_path_factory):
    """The selected sections' runs, started together, two at a time."""
    selected = [item.callspec.params["name"] for item in request.session.items
                if item.module is request.module and hasattr(item, "callspec")]
    root = tmp_path_factory.mktemp("bench_sections")
    with ThreadPoolExecutor(max_workers=2) as pool:
        yield {name: (pool.submit(_run_section, name, root / name), root / name) for name in selected}


# all in one pytest worker (scripts/test: --dist loadgroup): the fixture starts every section
@pytest.mark.xdist_group("bench_sections")
@pytest.mark.parametrize("name", SECTIONS)
def test_section_runs_at_its_tiny_setting(name, tiny_runs):
    future, folder = tiny_runs[name]
    proc = future.result()
    assert proc.returncode == 0, f"{name}: exit {proc.returncode}\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
    page = (folder / "bench" / f"{name}.md").read_text()
    lines = page.splitlines()
    assert lines[0].startswith("#") and f"scripts/bench {name}" in lines[0]
    assert lines[2].startswith("_") and "commit " in lines[2] and f"`{name} --tiny" in lines[2]
    assert "|---|" in page or name == "peers"        # a table (peers: absent unless installed)
