"""The sections of the benchmark harness, registered by their modules (one module each).

A section declares its options (argparse flags with their defaults), the tiny setting
(option values for a run of seconds, used by the tests) and whether it belongs to the
default "every section" invocation; `load_sections` imports every module of
`ancf_petsc.bench.sections`, so that adding a section is adding its module.
"""
import argparse
import importlib
import pkgutil
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

__all__ = ["Option", "Section", "SECTIONS", "option", "section", "load_sections"]


@dataclass(frozen=True)
class Option:
    flags: tuple[str, ...]
    kwargs: Mapping[str, Any]

    @property
    def dest(self) -> str:
        return self.flags[0].lstrip("-").replace("-", "_")


def option(*flags: str, **kwargs: Any) -> Option:
    """An argparse option of a section (the same flag may be declared by several sections,
    with the same default)."""
    return Option(flags, kwargs)


@dataclass(frozen=True)
class Section:
    name: str
    run: Callable[[argparse.Namespace], str]
    summary: str
    options: tuple[Option, ...] = ()
    tiny: Mapping[str, Any] = field(default_factory=dict)
    in_default: bool = True


SECTIONS: dict[str, Section] = {}


def section(name: str, summary: str, *, options: tuple[Option, ...] = (), tiny: Mapping[str, Any] | None = None,
            in_default: bool = True) -> Callable[[Callable[[argparse.Namespace], str]],
                                                Callable[[argparse.Namespace], str]]:
    """Register the decorated function as the section `name` (its page's text from args)."""
    def register(run: Callable[[argparse.Namespace], str]) -> Callable[[argparse.Namespace], str]:
        if name in SECTIONS and SECTIONS[name].run is not run:
            raise ValueError(f"bench: two sections named {name!r}")
        known = {o.dest for o in options}
        unknown = set(tiny or {}) - known
        if unknown:
            raise ValueError(f"bench section {name!r}: its tiny setting names options it does not declare: "
                             f"{sorted(unknown)}")
        SECTIONS[name] = Section(name, run, summary, tuple(options), dict(tiny or {}), in_default)
        return run
    return register


def load_sections() -> dict[str, Section]:
    """Import every module of ancf_petsc.bench.sections (each registers its section)."""
    from . import sections
    for info in sorted(pkgutil.iter_modules(sections.__path__), key=lambda m: m.name):
        if not info.name.startswith("_"):
            importlib.import_module(f"{sections.__name__}.{info.name}")
    return SECTIONS
