"""scripts/bench's harness (not its tables): several sections run each in a process of its
own with the invocation's options."""
import importlib.util
import sys

from conftest import ROOT


def load_bench():
    spec = importlib.util.spec_from_file_location("bench_script", ROOT / "scripts" / "bench.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_several_sections_pass_every_option_on_even_one_spelt_like_a_section(monkeypatch):
    """`--tag paths` is an option whose value is a section's name: each child must get it
    (before, the child's options were argv without the section names, and lost it)."""
    bench = load_bench()
    calls = []
    monkeypatch.setattr(bench.subprocess, "run", lambda cmd, **kw: calls.append(cmd))
    monkeypatch.setattr(bench, "warm_kernels", lambda: None)
    monkeypatch.delenv("ANCF_BENCH_WARM", raising=False)
    monkeypatch.setattr(sys, "argv", ["bench", "paths", "onset", "--tag", "paths", "--path-meshes", "8", "12",
                                      "--paths-newton", "modified"])
    bench.main()
    assert [c[2] for c in calls] == ["paths", "onset"]
    for cmd in calls:
        rest = cmd[3:]
        assert rest[rest.index("--tag") + 1] == "paths"
        i = rest.index("--path-meshes")
        assert rest[i + 1:i + 3] == ["8", "12"]
        assert rest[rest.index("--paths-newton") + 1] == "modified"
        assert "onset" not in rest and rest.count("paths") == 1     # no section among the options
