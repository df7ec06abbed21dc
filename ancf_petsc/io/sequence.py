"""Analyses in sequence: a scene's `[[analysis]]` tables, run in order (docs/guide/sequences.md).

A scene may hold several analyses, each a table of `[[analysis]]` with a `name`; the single
`[analysis]` table stays a sequence of one.  Each analysis is validated, built and run as a
scene of its own (the scene with that one analysis), in a subfolder of the results folder
named after it, and starts from the state the one before left: the coordinates, the plastic
history and, between dynamic analyses, the velocities.

Loads follow the convention of Abaqus' steps: a load acts from the analysis it names
(`[[load]] analysis = "NAME"`; by default the first) and is kept, at the value it reached
there, in every later one.  So each analysis' scene holds its own loads as the scene gives
them and the earlier loads at their final factor, held constant (a load table of one value:
for statics φ(λ) = f, for dynamics φ(t) = f).  A load's final factor is its time function
at the end of its analysis: φ(1) in statics, the last load factor of an arc length, φ(t_end)
in dynamics; the loads of a modal or buckling analysis do not act (they are a pattern) and
are not kept.  Fixes, symmetry planes and joints hold in every analysis; prescribed
displacements and an arc length after a loaded analysis are not (yet) available in a
sequence of more than one analysis.
"""
import copy
import re
from typing import Any, Optional

from ..solvers.time_functions import parse_time_function
from pathlib import Path
from typing import Sequence, Union

from .scene import SceneError, overridden, read_raw, validate

__all__ = ["SEQUENCE_NAME", "AnalysisSequence", "is_sequence", "load_any"]

SEQUENCE_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")


def is_sequence(raw: Any) -> bool:
    """Whether a raw scene holds [[analysis]] tables (rather than one [analysis] table)."""
    return isinstance(raw, dict) and isinstance(raw.get("analysis"), list)


class AnalysisSequence:
    """The analyses of a raw scene, each as the raw scene of its own (raw_for)."""

    def __init__(self, raw: dict[str, Any], file: str = "scene") -> None:
        self.file = file
        tables = raw["analysis"]
        if not tables or not all(isinstance(t, dict) for t in tables):
            raise SceneError(f"{file}: analysis: [[analysis]] must be one or more tables")
        self.names: list[str] = []
        for i, t in enumerate(tables):
            name = t.get("name")
            if not isinstance(name, str) or not SEQUENCE_NAME.match(name):
                raise SceneError(f"{file}: analysis[{i}].name: each [[analysis]] needs a name (a letter, then "
                                 f"letters, digits or _; it names its results subfolder and options prefix), "
                                 f"got {name!r}")
            if name in self.names:
                raise SceneError(f"{file}: analysis[{i}].name: duplicate analysis name {name!r}")
            self.names.append(name)
        self.tables = [{k: v for k, v in t.items() if k != "name"} for t in tables]
        self.types = [t.get("type", "static") for t in self.tables]
        loads = raw.get("load", [])
        self.starts: list[int] = []               # the analysis each load starts in
        for i, ld in enumerate(loads if isinstance(loads, list) else []):
            start = ld.get("analysis", self.names[0]) if isinstance(ld, dict) else self.names[0]
            if start not in self.names:
                raise SceneError(f"{file}: load[{i}].analysis: no [[analysis]] named {start!r} (analyses: "
                                 f"{', '.join(self.names)})")
            self.starts.append(self.names.index(start))
        self.raw = raw
        # imperfections from an analysis of this sequence: the index of that analysis (None: from a folder)
        self.imperfection_sources: list[Optional[int]] = []
        imperfections = raw.get("imperfection", [])
        for i, imp in enumerate(imperfections if isinstance(imperfections, list) else []):
            source = imp.get("analysis") if isinstance(imp, dict) else None
            if source is None:
                self.imperfection_sources.append(None)
                continue
            if source not in self.names or self.types[self.names.index(source)] not in ("modal", "buckling"):
                raise SceneError(f"{file}: imperfection[{i}].analysis: no modal or buckling [[analysis]] named "
                                 f"{source!r} (analyses: {', '.join(self.names)})")
            if isinstance(imp, dict) and "from" in imp:
                raise SceneError(f"{file}: imperfection[{i}].from: give one of from and analysis")
            self.imperfection_sources.append(self.names.index(source))
        self.results: Optional[Path] = None       # the sequence's results folder (the runner sets it)
        if len(self.names) > 1 and raw.get("prescribe"):
            raise SceneError(f"{file}: prescribe: prescribed displacements in a sequence of analyses are not "
                             "available yet (each analysis would start them again from the reference)")
        # the loads' factors when they are carried into a later analysis (end_of sets them; a
        # modal or buckling analysis' loads are a pattern, never carried: 0 from the start, so
        # that an arc length after a buckling analysis is valid before anything has run)
        self.factors: list[Optional[float]] = [0.0 if self.types[s] in ("modal", "buckling") else None
                                               for s in self.starts]
        # per analysis: (index in the scene's loads, position in its own scene's loads) of its own loads
        self._own: dict[int, list[tuple[int, int]]] = {}

    def raw_for(self, k: int) -> dict[str, Any]:
        """The raw scene of analysis k: its table as [analysis], its own loads as given, the
        loads of earlier analyses held at their final factors."""
        raw = copy.deepcopy({key: v for key, v in self.raw.items()
                             if key not in ("analysis", "load", "imperfection")})
        raw["analysis"] = copy.deepcopy(self.tables[k])
        imperfections = []
        given = self.raw.get("imperfection", [])
        if not isinstance(given, list):              # (malformed: the validator names it)
            raw["imperfection"] = copy.deepcopy(given)
            given = []
        for imp, source in zip(given, self.imperfection_sources):
            imp = copy.deepcopy(imp)
            if source is not None:
                if k <= source:                  # (the mode is not there yet: the geometry as given)
                    continue
                name = imp.pop("analysis")
                imp["from"] = str((self.results or Path(".")) / name)
            imperfections.append(imp)
        if imperfections:
            raw["imperfection"] = imperfections
        loads: list[Any] = []
        self._own[k] = []
        given_loads = self.raw.get("load", [])
        if not isinstance(given_loads, list):        # (malformed: the validator names it)
            raw["load"] = copy.deepcopy(given_loads)
            return raw
        for i, ld in enumerate(given_loads):
            if not isinstance(ld, dict):                # (malformed: the validator names it)
                loads.append(copy.deepcopy(ld))
                continue
            ld = {key: v for key, v in copy.deepcopy(ld).items() if key != "analysis"}
            if self.starts[i] == k:
                self._own[k].append((i, len(loads)))
                loads.append(ld)
            elif self.starts[i] < k:
                f = self.factors[i]
                if f is None:                    # (validation before the run: any factor will do)
                    f = 1.0
                if f == 0.0:
                    continue
                if self.types[k] == "arclength":
                    raise SceneError(f"{self.file}: analysis.{self.names[k]}: an arc length after an analysis "
                                     f"that leaves loads acting (load[{i}]) is not available yet (the arc "
                                     "length scales every load of its scene)")
                ld["time_function"] = {"table": [[0.0, f], [1.0, f]]}
                loads.append(ld)
        raw["load"] = loads
        return raw

    def reads_results(self, k: int) -> bool:
        """Whether analysis k's model reads a mode that an earlier analysis of the sequence
        writes (it cannot be built before that one has run)."""
        return any(source is not None and source < k for source in self.imperfection_sources)

    def validate_all(self) -> list[tuple[dict[str, Any], dict[str, Any]]]:
        """(raw, validated scene) of every analysis (bad input: SceneError naming the analysis)."""
        return [self.validated(k) for k in range(len(self.names))]

    def validated(self, k: int) -> tuple[dict[str, Any], dict[str, Any]]:
        """(raw_for(k), that raw validated), the loads carried at the factors known now."""
        raw = self.raw_for(k)
        if self.types[k] == "buckling" and not self._own[k] and not self.raw.get("prescribe") and k > 0:
            raise SceneError(f"{self.file}: analysis.{self.names[k]}: a buckling analysis needs loads of its own "
                             f"(`[[load]] analysis = \"{self.names[k]}\"`): they are the pattern whose load factors "
                             "it finds; the loads of the analyses before it are its preload")
        try:
            return raw, validate(raw, self.file)
        except SceneError as err:
            text = str(err)
            head = f"{self.file}: analysis."
            if text.startswith(head):
                text = f"{head}{self.names[k]}.{text[len(head):]}"
            elif len(self.names) > 1:
                text = f"{text} (in the analysis {self.names[k]!r})"
            raise SceneError(text) from None

    def factors_through(self, k: int) -> list[Optional[float]]:
        """The carried factors of the loads that start in analyses 0..k, in the scene's order
        (what a boundary checkpoint stores)."""
        return [self.factors[i] for i, s in enumerate(self.starts) if s <= k]

    def restore_factors(self, k: int, factors: list[Optional[float]]) -> bool:
        """Set the factors of the loads that start in analyses 0..k (factors_through(k) of an
        earlier run); False where the scene gives those analyses another number of loads."""
        started = [i for i, s in enumerate(self.starts) if s <= k]
        if len(started) != len(factors):
            return False
        for i, f in zip(started, factors):
            self.factors[i] = f
        return True

    def end_of(self, k: int, scene: dict[str, Any], last_load_factor: float) -> None:
        """Analysis k (its validated scene) ended at last_load_factor (an arc length's λ):
        the factors at which its own loads are carried into the analyses after it."""
        a = scene["analysis"]
        for i, position in self._own[k]:
            tf = parse_time_function(scene["load"][position]["time_function"])
            if a.type in ("modal", "buckling"):
                self.factors[i] = 0.0                  # a pattern, not applied
            elif a.type == "arclength":
                self.factors[i] = last_load_factor
            elif a.type == "dynamic":
                self.factors[i] = tf(a.t_end)
            else:                                       # static: φ(λ = 1) ('constant': λ itself)
                self.factors[i] = tf(1.0)


def load_any(path: Union[str, Path], overrides: Sequence[str] = ()) -> list[dict[str, Any]]:
    """Read, override and validate a scene file of one analysis or a sequence: the validated
    scene of each analysis (SceneError naming the cause)."""
    path = Path(path)
    raw = overridden(read_raw(path), overrides, path.name)
    if is_sequence(raw):
        return [scene for _, scene in AnalysisSequence(raw, file=path.name).validate_all()]
    return [validate(raw, path.name)]
