"""Running cases the way a user does, repeating them fairly, and stamping the pages.

- `run` starts `ancf-petsc run` (under `mpirun -n RANKS` for more than one rank) and
  returns the history and run.json; `run_or_record` / `try_run` keep a run that stopped
  early as an outcome.
- `alternate` repeats several cases in turn (case A, B, A, B, ...), so that this shared
  machine's speed, which moves by 10-25 % within minutes and up to 2x within an hour, hits
  every case alike; `Spread` is the median with the least and largest value.
- `Table` writes a Markdown table from its column names; `stamp` the line under each
  page's title: date, commit (and whether the tree had uncommitted changes), cores, CPU,
  the invocation.

The tiny setting of the tests (`--tiny`) also stops every run after a few steps
(ANCF_BENCH_STEP_LIMIT, `ancf-petsc run --max-steps`) and runs every case on one rank
(MPI is the suite's other tests' business): the tables then hold what those steps gave,
which checks that each section runs, not its figures.
"""
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterator, Sequence, TypeVar

__all__ = ["baseline_tree", "ROOT", "PY", "PLATE", "CYLINDER", "STEP_LIMIT_VARIABLE", "tiny", "tiny_subset", "cli_command", "run", "run_json", "warm_up",
           "run_median", "median_run", "run_or_record", "try_run", "warm_process_time", "Spread", "alternate",
           "Table", "stamp", "cpu_model", "warm_kernels"]

ROOT = Path(__file__).resolve().parents[2]
_VENV_PY = ROOT / ".venv" / "bin" / "python"
PY = str(_VENV_PY) if _VENV_PY.exists() else sys.executable

PLATE = ROOT / "tests" / "data" / "scenes" / "clamped_plate.toml"
CYLINDER = ROOT / "runs" / "li2021_5_2_pinched_cylinder.toml"   # §5.2, the scene of every cylinder section

STEP_LIMIT_VARIABLE = "ANCF_BENCH_STEP_LIMIT"

T = TypeVar("T")


def tiny() -> bool:
    """Whether this is the tests' tiny setting (every run stopped after a few steps)."""
    return bool(os.environ.get(STEP_LIMIT_VARIABLE))


def tiny_subset(items: Sequence[T]) -> list[T]:
    """items; in the tiny setting their first and last where there are more than three (a
    sweep's reference is its last)."""
    if not tiny() or len(items) <= 3:
        return list(items)
    return [items[k] for k in sorted({0, len(items) - 1})] if items else []


def cli_command(scene: Path | str, out: Path | str, sets: Sequence[str] = (), ranks: int = 1,
                extra: Sequence[str] = ()) -> list[str]:
    """The command line of `ancf-petsc run` for a case (the tiny setting: its step limit, one rank)."""
    cmd = [PY, "-m", "ancf_petsc.cli", "run", str(scene), "--out", str(out), "--quiet", *extra]
    for k in sets:
        cmd += ["--set", k]
    if os.environ.get(STEP_LIMIT_VARIABLE):
        cmd += ["--max-steps", os.environ[STEP_LIMIT_VARIABLE]]
        ranks = 1
    return ["mpirun", "-n", str(ranks), *cmd] if ranks > 1 else cmd


def run_json(scene: Path | str, ranks: int, tmp: Path | str, extra: Sequence[str] = ()) -> dict[str, Any]:
    """run.json of a run into tmp/out<ranks> (extra: raw command-line arguments)."""
    out = Path(tmp) / f"out{ranks}"
    subprocess.run(cli_command(scene, out, ranks=ranks, extra=extra), check=True, cwd=ROOT)
    return json.loads((out / "run.json").read_text())


def run(scene: Path | str, out: Path | str, sets: Sequence[str] = (), ranks: int = 2,
        petsc_options: Sequence[str] = (), tree: Path | None = None) -> tuple[dict[str, Any], dict[str, Any]]:
    """(history, run.json) of a run; run.json gains process_wall_s (start-up and exit
    included).  tree: run the ancf_petsc of another checkout (compare's baseline worktree)."""
    if ranks > 1 and "petsc4py.PETSc" in sys.modules:
        raise RuntimeError("bench: PETSc (and MPI) are initialised in this process, and Open MPI then refuses "
                           "the mpirun of a 2-rank run without a word: run in-process parts last")
    env = None if tree is None else {**os.environ, "PYTHONPATH": str(tree)}
    start = time.perf_counter()
    subprocess.run(cli_command(scene, out, sets, ranks, petsc_options), check=True, cwd=tree or ROOT, env=env)
    process_wall = time.perf_counter() - start
    from ..plot import read_history
    info = json.loads((Path(out) / "run.json").read_text())
    info["process_wall_s"] = process_wall
    return read_history(out), info


@contextmanager
def baseline_tree(baseline: str, section: str) -> Iterator[tuple[str, Path]]:
    """(the short hash of the commit `baseline`, a git worktree of it in a temporary folder,
    removed afterwards): the earlier tree a section runs beside this one (the same .venv).
    In the tiny setting, which times nothing, the "baseline" is this tree itself: a new
    worktree's Numba kernels compile from scratch (their cache is keyed by the source's path),
    25 s of the suite for nothing the tiny tables check; the worktree itself is tested
    (tests/test_bench_harness.py)."""
    rev = subprocess.run(["git", "rev-parse", "--short", baseline], cwd=ROOT, capture_output=True, text=True)
    if rev.returncode:
        raise SystemExit(f"{section}: --baseline {baseline!r} is not a commit of {ROOT}: {rev.stderr.strip()}")
    base_rev = rev.stdout.strip()
    if tiny():
        yield base_rev, ROOT
        return
    with tempfile.TemporaryDirectory() as tmp:
        base = Path(tmp) / "baseline"
        subprocess.run(["git", "worktree", "add", "--detach", str(base), base_rev], cwd=ROOT, check=True,
                       capture_output=True)
        try:
            yield base_rev, base
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(base)], cwd=ROOT, capture_output=True)


def warm_up(scene: Path | str, out: Path | str, sets: Sequence[str] = ()) -> None:
    """A run (one rank) that fills the Numba cache before anything is timed; none in the tiny
    setting, which times nothing."""
    if not tiny():
        run(scene, out, sets, ranks=1)


def run_median(scene: Path | str, out: Path | str, sets: Sequence[str] = (), ranks: int = 2,
               repeats: int = 3) -> tuple[dict[str, Any], dict[str, Any]]:
    """`run` `repeats` times (into out_0, out_1, ...): the run of the median wall time."""
    return median_run([run(scene, f"{out}_{r}", sets, ranks=ranks) for r in range(repeats)])


def median_run(runs: Sequence[tuple[dict[str, Any], dict[str, Any]]]) -> tuple[dict[str, Any], dict[str, Any]]:
    """The (history, run.json) of median wall time among runs."""
    return sorted(runs, key=lambda hr: hr[1]["wall_time_s"])[len(runs) // 2]


def run_or_record(scene: Path | str, out: Path | str, sets: Sequence[str] = (),
                  ranks: int = 2, petsc_options: Sequence[str] = ()) -> tuple[dict[str, Any] | None, dict[str, Any]]:
    """(history, run.json) of a run; (None, run.json) of one that stopped early, ({} where
    nothing was written: refused input)."""
    try:
        return run(scene, out, sets, ranks=ranks, petsc_options=petsc_options)
    except subprocess.CalledProcessError:
        path = Path(out) / "run.json"
        return None, json.loads(path.read_text()) if path.exists() else {}


def try_run(scene: Path | str, out: Path | str, sets: Sequence[str], ranks: int = 2,
            petsc_options: Sequence[str] = ()) -> tuple[dict[str, Any], dict[str, Any]] | str:
    """(history, run.json) of a run, or the reason it stopped early (a string); petsc_options:
    raw command-line arguments (a step limit: a run it stops ends early, its history kept)."""
    h, info = run_or_record(scene, out, sets, ranks, petsc_options)
    return (h, info) if h is not None else str(info.get("reason", "refused (bad input)"))


def warm_process_time(repeats: int = 5) -> float:
    """Median whole-process wall time of `ancf-petsc run runs/sze_3_1_end_shear.toml` after
    one run that may compile (none in the tiny setting)."""
    scene = ROOT / "runs" / "sze_3_1_end_shear.toml"
    ts = []
    with tempfile.TemporaryDirectory() as tmp:
        first = 0 if tiny() else 1
        for k in range(repeats + first):
            t = time.perf_counter()
            subprocess.run(cli_command(scene, tmp), check=True, cwd=ROOT)
            if k >= first:
                ts.append(time.perf_counter() - t)
    return statistics.median(ts)


@dataclass(frozen=True)
class Spread:
    """Repeated measurements of one quantity: the median and the range."""
    values: tuple[float, ...]

    @property
    def median(self) -> float:
        return float(statistics.median(self.values))

    @property
    def low(self) -> float:
        return min(self.values)

    @property
    def high(self) -> float:
        return max(self.values)

    def format(self, fmt: str = "{:.2f}") -> str:
        """'median (least–largest)', or the value alone for one measurement."""
        if len(self.values) == 1:
            return fmt.format(self.values[0])
        return f"{fmt.format(self.median)} ({fmt.format(self.low)}–{fmt.format(self.high)})"


def alternate(cases: Sequence[Callable[[int], T]], repeats: int) -> list[list[T]]:
    """Each case called `repeats` times, in turn (case 0, 1, ..., 0, 1, ...); the argument
    is the repetition's index.  Returns each case's results in order."""
    results: list[list[T]] = [[] for _ in cases]
    for r in range(repeats):
        for k, case in enumerate(cases):
            results[k].append(case(r))
    return results


class Table:
    """A Markdown table: Table("case", "ms / step").add(label, value).lines()."""

    def __init__(self, *columns: str):
        self.columns = columns
        self.rows: list[tuple[str, ...]] = []

    def add(self, *cells: object) -> "Table":
        if len(cells) != len(self.columns):
            raise ValueError(f"bench: a row of {len(cells)} cells in a table of {len(self.columns)} columns "
                             f"({', '.join(self.columns)})")
        self.rows.append(tuple(str(c) for c in cells))
        return self

    def lines(self) -> list[str]:
        out = ["| " + " | ".join(self.columns) + " |", "|" + "---|" * len(self.columns)]
        return out + ["| " + " | ".join(r) + " |" for r in self.rows]


def _git(*args: str) -> str:
    done = subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True)
    return done.stdout.strip() if done.returncode == 0 else ""


def tree_is_dirty() -> bool:
    """Whether tracked files differ from the commit (the pages and figures the bench writes
    itself left out)."""
    return bool(_git("status", "--porcelain", "--untracked-files=no", "--", ".", ":!bench", ":!docs/figures"))


def stamp(invocation: str) -> str:
    """The line under a page's title: date, commit, clean or not, machine, invocation."""
    commit = _git("rev-parse", "--short", "HEAD") or "unknown"
    dirty = " with uncommitted changes" if tree_is_dirty() else ""
    return (f"_{time.strftime('%Y-%m-%d')}, commit {commit}{dirty}, {os.cpu_count()} cores ({cpu_model()}), "
            f"`{invocation}`_")


def cpu_model() -> str:
    """The CPU's model name and widest vector unit (machines of this size differ in both)."""
    try:
        info = Path("/proc/cpuinfo").read_text()
    except OSError:
        return "unknown CPU"
    model = next((line.split(":", 1)[1].strip() for line in info.splitlines() if line.startswith("model name")),
                 "unknown CPU")
    flags = next((line.split(":", 1)[1].split() for line in info.splitlines() if line.startswith("flags")), [])
    vector = next((f for f in ("avx512f", "avx2", "avx", "sse4_2") if f in flags), "")
    return f"{model}, {vector}" if vector else model


WARM_UP = """
import sys
from pathlib import Path
from ancf_petsc import api
for k, scene in enumerate(sorted(Path(sys.argv[1]).glob("*.toml"))):
    try:
        api.run(scene, out=Path(sys.argv[2]) / str(k), step_limit=2)
    except Exception:          # a first step that fails still compiled its kernels
        pass
"""


def warm_kernels() -> None:
    """Run every scene of runs/ for its first two steps (one child process, one rank), so that
    the Numba kernels of every signature the sections use are in the cache before anything is
    timed: a fresh clone has no cache, and its first run of each kind would time the compiler
    (seen: the first §5.2 8x8 row of `arclength` at 15.7 s instead of 6)."""
    # Python's own byte code too: with PYTHONDONTWRITEBYTECODE set (as on some machines) a fresh
    # clone, or a copied venv whose sources' times changed, compiled ~400 modules from source in
    # every process (seen: 0.3 s more setup in each run of a scene); compileall writes them anyway
    site = sorted((ROOT / ".venv" / "lib").glob("python*/site-packages"))
    subprocess.run([PY, "-m", "compileall", "-q", "-j", "0", str(ROOT / "ancf_petsc"), *map(str, site)],
                   cwd=ROOT, capture_output=True)
    with tempfile.TemporaryDirectory() as tmp:
        subprocess.run([PY, "-c", WARM_UP, str(ROOT / "runs"), tmp], cwd=ROOT, capture_output=True)
