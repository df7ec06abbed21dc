"""python -m ancf_petsc.bench [SECTION ...] [options]  (scripts/bench): write bench/SECTION.md.

With no section, every section of the default list, each in a process of its own (sections
that use PETSc in-process initialise MPI, after which Open MPI refuses the mpirun of a
2-rank case started from that process).  `--tiny`: each section's tiny setting and every
run stopped after a few steps (the tests' check that the section runs, not a measurement).
"""
import argparse
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

from .harness import PY, ROOT, STEP_LIMIT_VARIABLE, stamp, warm_kernels
from .registry import Option, Section, load_sections, option

__all__ = ["main", "parser", "options_of", "all_options", "GLOBAL_OPTIONS"]

TINY_STEP_LIMIT = 1


GLOBAL_OPTIONS = (
    option("--tag", default="", help="write bench/<section>_<tag>.md instead of bench/<section>.md (a part of a "
           "long section run on its own, e.g. paths --path-meshes 32 --tag 32)"),
    option("--tiny", action="store_true", default=False,
           help="each section's tiny setting, every run stopped after a few steps (a check that it runs)"),
    option("--out", default=str(ROOT / "bench"), help="folder of the pages (default bench/)"),
    option("--figures", default=str(ROOT / "docs" / "figures"),
           help="folder of the figures some pages draw (default docs/figures/)"),
)


def all_options(sections: dict[str, Section]) -> list[Option]:
    """The harness's options and every section's, each once (a flag that several sections
    declare must have one default)."""
    out: list[Option] = list(GLOBAL_OPTIONS)
    declared: dict[str, tuple[str, Any]] = {o.dest: ("the harness", o.kwargs.get("default")) for o in out}
    for name in sorted(sections):
        for opt in sections[name].options:
            if opt.dest in declared:
                first, default = declared[opt.dest]
                if default != opt.kwargs.get("default"):
                    raise ValueError(f"bench: option {opt.flags[0]} declared by {first} and {name} with different "
                                     f"defaults ({default!r}, {opt.kwargs.get('default')!r})")
                continue
            declared[opt.dest] = (name, opt.kwargs.get("default"))
            out.append(opt)
    return out


def parser(sections: dict[str, Section]) -> argparse.ArgumentParser:
    names = sorted(sections)
    lines = [f"  {name}: {sections[name].summary}" + ("" if sections[name].in_default else " (not in the default list)")
             for name in names]
    p = argparse.ArgumentParser(prog="scripts/bench", description=__doc__ + "\nsections:\n" + "\n".join(lines),
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("which", nargs="*", metavar="SECTION",
                   help="sections to run (default: every section of the default list)")
    for opt in all_options(sections):
        p.add_argument(*opt.flags, **opt.kwargs)
    return p


def options_of(options: list[Option], args: argparse.Namespace) -> list[str]:
    """The command line of args' options that differ from their defaults (the sections left
    out), for a child process: rebuilt from the parsed values, since an option's value may be
    spelt like a section (`--tag paths`) and cannot be told from one in argv."""
    out = []
    for opt in options:
        value = getattr(args, opt.dest)
        if value == opt.kwargs.get("default"):
            continue
        out.append(opt.flags[0])
        if opt.kwargs.get("action") == "store_true":
            continue
        out += [str(v) for v in value] if isinstance(value, list) else [str(value)]
    return out


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    sections = load_sections()
    p = parser(sections)
    args = p.parse_args(argv)
    unknown = [name for name in args.which if name not in sections]
    if unknown:
        p.error(f"no section {', '.join(map(repr, unknown))} (sections: {', '.join(sorted(sections))})")
    which = args.which or [name for name in sorted(sections) if sections[name].in_default]
    if args.tiny:
        os.environ[STEP_LIMIT_VARIABLE] = str(TINY_STEP_LIMIT)
    elif not os.environ.get("ANCF_BENCH_WARM"):
        warm_kernels()
    if len(which) > 1:
        options = options_of(all_options(sections), args)
        env = {**os.environ, "ANCF_BENCH_WARM": "1", "ANCF_BENCH_INVOCATION": " ".join(argv) or "default"}
        for name in which:
            subprocess.run([PY, "-m", "ancf_petsc.bench", name, *options], cwd=ROOT, env=env, check=True)
        return
    name = which[0]
    if args.tiny:
        # the section's tiny values where the command line left the default
        p.set_defaults(**sections[name].tiny)
        args = p.parse_args(argv)
    text = sections[name].run(args)
    line = stamp(os.environ.get("ANCF_BENCH_INVOCATION") or " ".join(argv) or "default")
    out_dir = Path(args.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    page = f"{name}_{args.tag}" if args.tag else name
    (out_dir / f"{page}.md").write_text(text.replace("\n\n", "\n\n" + line + "\n\n", 1))
    print(text)


if __name__ == "__main__":
    main()
