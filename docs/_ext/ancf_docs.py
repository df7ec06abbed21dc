"""Pages generated when the documentation builds (nothing here is typed by hand):

- reference/scene_keys: every key of the other tables with its default, what it takes and
  what it means (ancf_petsc/io/scene_keys.py, which the scene reader takes them from);
- reference/analysis_keys: every [analysis] key of each analysis type with its default,
  the values it takes and what it means, read from the declarations the scene reader
  checks against (ancf_petsc/solvers/settings.py, `key(...)`): the page and the validator
  cannot disagree;
- benchmarks/<section>: each stamped table of bench/ (made by `scripts/bench`), whole.

They are written into docs/_generated/ (not in git) before Sphinx reads the sources."""
import math
from pathlib import Path

DOCS = Path(__file__).resolve().parents[1]
ROOT = DOCS.parent
GENERATED = DOCS / "_generated"


def _write(path: Path, text: str) -> None:
    """Write only when the text changed (Sphinx then rebuilds only what changed)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    if not path.exists() or path.read_text() != text:
        path.write_text(text)


def _value(x):
    if isinstance(x, str):
        return f'`"{x}"`'
    if isinstance(x, bool):
        return "`true`" if x else "`false`"
    if isinstance(x, float) and math.isinf(x):
        return "∞"
    if x is None:
        return "—"
    return f"`{x}`"


def _takes(spec) -> str:
    if spec.choices:
        return " or ".join(_value(c) for c in spec.choices)
    if spec.kind != "number":
        return spec.kind
    parts = []
    if spec.lo is not None:
        parts.append(f"{'>' if spec.lo_open else '≥'} {spec.lo:g}")
    if spec.hi is not None:
        parts.append(f"{'<' if spec.hi_open else '≤'} {spec.hi:g}")
    what = "integer" if spec.integer else "number"
    return f"{what} {', '.join(parts)}" if parts else what


def analysis_keys_page() -> str:
    from ancf_petsc.io.scene import SETTINGS
    from ancf_petsc.solvers.settings import key_specs
    lines = ["# `[analysis]` keys", "",
             "Generated from the declarations the scene reader checks against "
             "(`ancf_petsc/solvers/settings.py`): a key not listed for an analysis type is refused "
             "naming it, and every bound and choice below is enforced with a message that names the key.", ""]
    for atype, settings in SETTINGS.items():
        lines += [f"## `type = \"{atype}\"`", "", "| key | default | takes | meaning |", "|---|---|---|---|"]
        for name, default, spec in key_specs(settings):
            shown = "required" if spec.required else _value(default)
            meaning = spec.doc.replace("|", "\\|").replace("\n", " ")
            lines.append(f"| `{name}` | {shown} | {_takes(spec)} | {meaning} |")
        lines.append("")
    return "\n".join(lines)


_TABLE_TITLES = {"top": "Top level", "shell": "`[[body]]`, a shell", "rigid": "`[[body]]`, `type = \"rigid\"`",
                 "material": "`[material.NAME]`", "fix": "`[[fix]]`", "prescribe": "`[[prescribe]]`",
                 "load": "`[[load]]`", "joint": "`[[joint]]`", "seam": "`[[seam]]`", "symmetry": "`[[symmetry]]`",
                 "imperfection": "`[[imperfection]]`",
                 "probe": "`[[probe]]`",
                 "output": "`[output]`"}


def scene_keys_page() -> str:
    """Every key of every table outside [analysis], from io/scene_keys.py."""
    from ancf_petsc.io.scene_keys import REQUIRED, TABLES
    lines = ["# Scene keys, table by table", "",
             "Generated from the declarations the scene reader takes its keys, defaults and checks from "
             "(`ancf_petsc/io/scene_keys.py`); the `[analysis]` keys are on "
             "[their own page](../reference/analysis_keys.md), "
             "and [the scene reference](../reference/scene.md) explains the selectors, the probes' quantities and the loads at "
             "length. A key not listed for its table is refused naming it.", ""]
    for name, table in TABLES.items():
        lines += [f"## {_TABLE_TITLES[name]}", "", "| key | default | takes | meaning |", "|---|---|---|---|"]
        for k in table:
            shown = "required" if k.default is REQUIRED else ("—" if k.default is None else _value(k.default))
            cells = [c.replace("|", "\\|") for c in (k.described(), k.doc)]
            lines.append(f"| `{k.name}` | {shown} | {cells[0]} | {cells[1]} |")
        lines.append("")
    return "\n".join(lines)


def benchmark_pages() -> list[str]:
    """One page per bench/*.md (its stamp and tables as scripts/bench wrote them)."""
    names = []
    for table in sorted((ROOT / "bench").glob("*.md")):
        text = table.read_text()
        # links of a table are relative to bench/; from docs/_generated/benchmarks/ they are one
        # folder further down
        text = text.replace("](../docs/", "](../../")
        _write(GENERATED / "benchmarks" / table.name,
               f"# `scripts/bench {table.stem}`\n\n_The table as `scripts/bench` wrote it in `bench/{table.name}`._"
               f"\n\n{text}")
        names.append(table.stem)
    return names


def generate(app=None) -> None:
    _write(GENERATED / "analysis_keys.md", analysis_keys_page())
    _write(GENERATED / "scene_keys.md", scene_keys_page())
    names = benchmark_pages()
    _write(GENERATED / "benchmarks" / "index.md",
           "# Benchmark tables\n\nEvery table is regenerated by `scripts/bench` (one command, all sections; "
           "`scripts/bench --help` lists them), stamped with its commit, date and machine. The docs quote "
           "figures only from these pages.\n\n```{toctree}\n:maxdepth: 1\n\n" + "\n".join(names) + "\n```\n")


def setup(app):
    app.connect("builder-inited", generate)
    return {"parallel_read_safe": True, "version": "1"}
