"""The scene reader under mutation: --fuzz-mutants mutants of the runs/ scenes, each run for its
first step; outcomes and the distinct messages (the suite runs a few hundred)."""
import argparse
import shutil
import tempfile
import time
from pathlib import Path

from ..registry import option, section

__all__ = ["fuzz"]


@section("fuzz", "the scene reader under mutation (ancf_petsc/bench/scene_fuzz.py): mutants of the runs/ "
         "scenes, each run for its first step; outcomes, distinct messages",
         options=(option("--fuzz-mutants", type=int, default=3000, help="fuzz: number of mutants"),
                  option("--fuzz-seed", type=int, default=20261215, help="fuzz: random seed")),
         tiny={"fuzz_mutants": 5})
def fuzz(args: argparse.Namespace) -> str:
    """The long sweep of the scene fuzzer (the test suite runs 300 derandomized mutants):
    mutants drawn uniformly over (scene, key path, mutation kind) with a fixed seed, each
    run in-process for its first step; any outcome the promise does not allow stops the
    sweep with the mutant named."""
    import random
    from collections import Counter
    from .. import scene_fuzz as fz
    bases = fz.base_scenes()
    paths = {name: fz.paths(raw) for name, raw in bases.items()}
    rng = random.Random(args.fuzz_seed)
    outcomes: Counter[str] = Counter()
    messages: Counter[tuple[str, str]] = Counter()
    kinds: Counter[tuple[str, str]] = Counter()
    t0 = time.perf_counter()
    tried = 0
    with tempfile.TemporaryDirectory() as tmp:
        while tried < args.fuzz_mutants:
            name = rng.choice(sorted(bases))
            path, kind = rng.choice(paths[name]), rng.choice(fz.KINDS)
            raw = fz.mutate(bases[name], path, kind)
            if raw is None:
                continue
            work = Path(tmp) / str(tried)
            outcome, message = fz.run_mutant(raw, name, work)
            shutil.rmtree(work, ignore_errors=True)
            if outcome is None:
                continue
            tried += 1
            outcomes[outcome] += 1
            kinds[(kind, outcome)] += 1
            if message:
                text = message[len(name) + 2:] if message.startswith(name + ": ") else message
                messages[(outcome, fz.normalised(text))] += 1
    wall = time.perf_counter() - t0
    lines = ["# Scene fuzzing (`scripts/bench fuzz`)", "",
             f"{tried} mutants of the {len(bases)} scenes of runs/ (seed {args.fuzz_seed}), {wall:.0f} s: "
             f"{outcomes['ran']} ran their first step, {outcomes['input']} refused with a message naming the key "
             f"(exit 2, nothing written), {outcomes['step']} reported an unconverged first step (exit 3); "
             f"no traceback, no internal error. {len(messages)} distinct messages (numbers and quoted values "
             "removed).", "",
             "| mutation | ran | refused (2) | step failed (3) |", "|---|---|---|---|"]
    for kind in fz.KINDS:
        lines.append(f"| {kind} | {kinds[(kind, 'ran')]} | {kinds[(kind, 'input')]} | {kinds[(kind, 'step')]} |")
    lines += ["", "The most frequent messages:", "", "| count | exit | message (after the file name) |",
              "|---|---|---|"]
    for (outcome, message), count in messages.most_common(25):
        code = {"input": 2, "step": 3}[outcome]
        lines.append(f"| {count} | {code} | `{message.replace('|', '/')[:140]}` |")
    return "\n".join(lines) + "\n"
