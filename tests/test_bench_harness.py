"""The benchmark harness (ancf_petsc/bench), not its tables: the sections' registry, the
invocation of several sections, repeated runs, tables and the stamp."""
import sys

import pytest

from ancf_petsc.bench import __main__ as bench
from ancf_petsc.bench import harness
from ancf_petsc.bench.registry import load_sections, option, section
from conftest import ROOT


def test_several_sections_pass_every_option_on_even_one_spelt_like_a_section(monkeypatch):
    """`--tag paths` is an option whose value is a section's name: each child must get it
    (before, the child's options were argv without the section names, and lost it)."""
    calls = []
    monkeypatch.setattr(bench.subprocess, "run", lambda cmd, **kw: calls.append(cmd))
    monkeypatch.setattr(bench, "warm_kernels", lambda: None)
    monkeypatch.delenv("ANCF_BENCH_WARM", raising=False)
    monkeypatch.setattr(sys, "argv", ["bench", "paths", "onset", "--tag", "paths", "--path-meshes", "8", "12",
                                      "--paths-newton", "modified"])
    bench.main()
    assert [c[3] for c in calls] == ["paths", "onset"]          # python -m ancf_petsc.bench SECTION ...
    for cmd in calls:
        rest = cmd[4:]
        assert rest[rest.index("--tag") + 1] == "paths"
        i = rest.index("--path-meshes")
        assert rest[i + 1:i + 3] == ["8", "12"]
        assert rest[rest.index("--paths-newton") + 1] == "modified"
        assert "onset" not in rest and rest.count("paths") == 1     # no section among the options


def test_every_section_is_registered_by_its_own_module_and_listed():
    """Each module of sections/ registers one section or more; the default list is every one
    but those that need --baseline (compare, path_accuracy: an earlier commit to run beside)."""
    sections = load_sections()
    modules = {p.stem for p in (ROOT / "ancf_petsc" / "bench" / "sections").glob("*.py")
               if not p.stem.startswith("_")}
    owners = {s.run.__module__.rsplit(".", 1)[1] for s in sections.values()}
    assert owners == modules
    assert {n for n, s in sections.items() if not s.in_default} == {"compare", "path_accuracy"} == \
        {n for n, s in sections.items() if any(o.dest == "baseline" for o in s.options)}
    parser = bench.parser(sections)
    help_text = parser.format_help()
    for name in sections:
        assert f"  {name}: " in help_text


def test_a_tiny_setting_may_only_name_the_sections_own_options():
    with pytest.raises(ValueError, match="does not declare"):
        section("not_a_section", "x", options=(option("--a-size", type=int, default=1),), tiny={"b_size": 2})(
            lambda args: "")


def test_an_unknown_section_is_refused_with_the_list(capsys):
    with pytest.raises(SystemExit):
        bench.main(["nosuch"])
    assert "no section 'nosuch'" in capsys.readouterr().err


def test_alternate_runs_the_cases_in_turn_and_spread_reports_median_and_range():
    order = []
    results = harness.alternate([lambda r: order.append(("a", r)) or 10 + r,
                                 lambda r: order.append(("b", r)) or 20 - r], 3)
    assert order == [("a", 0), ("b", 0), ("a", 1), ("b", 1), ("a", 2), ("b", 2)]
    assert results == [[10, 11, 12], [20, 19, 18]]
    s = harness.Spread((3.0, 1.0, 2.0))
    assert (s.median, s.low, s.high) == (2.0, 1.0, 3.0)
    assert s.format("{:.1f}") == "2.0 (1.0–3.0)"
    assert harness.Spread((4.0,)).format("{:.1f}") == "4.0"


def test_table_rows_must_have_a_cell_per_column():
    t = harness.Table("case", "ms / step").add("a", "1.0")
    assert t.lines() == ["| case | ms / step |", "|---|---|", "| a | 1.0 |"]
    with pytest.raises(ValueError, match="2 columns"):
        t.add("only one")


def test_the_stamp_names_a_tree_with_uncommitted_changes(monkeypatch):
    monkeypatch.setattr(harness, "_git", lambda *a: "abc1234" if a[0] == "rev-parse" else " M ancf_petsc/cli.py")
    assert "commit abc1234 with uncommitted changes" in harness.stamp("x")
    monkeypatch.setattr(harness, "_git", lambda *a: "abc1234" if a[0] == "rev-parse" else "")
    line = harness.stamp("paths --tiny")
    assert "commit abc1234," in line and "uncommitted" not in line and "`paths --tiny`" in line


def test_the_package_edits_no_import_path():
    for path in (ROOT / "ancf_petsc" / "bench").rglob("*.py"):
        assert "sys.path" not in path.read_text(), path


def test_baseline_tree_is_a_worktree_of_the_commit_and_is_removed(monkeypatch):
    """Outside the tiny setting `baseline_tree` checks the commit out in a temporary git
    worktree (its files, not this tree's) and removes it afterwards; in the tiny setting (the
    sections' tests) it is this tree itself, whose Numba cache is warm; an unknown commit is
    refused by name."""
    monkeypatch.delenv(harness.STEP_LIMIT_VARIABLE, raising=False)
    head = harness.subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True,
                                  text=True, check=True).stdout.strip()
    with harness.baseline_tree("HEAD", "compare") as (rev, base):
        assert rev == head and base != ROOT
        assert (base / "ancf_petsc" / "bench" / "harness.py").is_file()
        listed = harness.subprocess.run(["git", "worktree", "list"], cwd=ROOT, capture_output=True, text=True).stdout
        assert str(base) in listed
    assert not base.exists()
    assert str(base) not in harness.subprocess.run(["git", "worktree", "list"], cwd=ROOT, capture_output=True,
                                                   text=True).stdout
    monkeypatch.setenv(harness.STEP_LIMIT_VARIABLE, "2")
    with harness.baseline_tree("HEAD", "compare") as (rev, base):
        assert rev == head and base == ROOT
    with pytest.raises(SystemExit, match="'no-such-commit' is not a commit"):
        with harness.baseline_tree("no-such-commit", "compare"):
            pass
