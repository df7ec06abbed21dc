"""The architecture's rules (docs/architecture.md), checked on the source: they fail when a
change breaks them."""
import ast

from conftest import ROOT, RUNS

PACKAGE = ROOT / "ancf_petsc"


def _modules(folder):
    return sorted((PACKAGE / folder).rglob("*.py")) if folder else sorted(PACKAGE.rglob("*.py"))


def test_no_private_attribute_crosses_an_object():
    """x._name only on self (or cls): no module reads another object's private state."""
    found = []
    for path in _modules(""):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Attribute) and node.attr.startswith("_") and not node.attr.startswith("__"):
                # (os._exit is the standard library's public way to end without finalising)
                if not (isinstance(node.value, ast.Name) and node.value.id in ("self", "cls")) \
                        and ast.unparse(node) != "os._exit":
                    found.append(f"{path.relative_to(ROOT)}:{node.lineno}: {ast.unparse(node)}")
    assert not found, "\n".join(found)


def _imports(path):
    """The ancf_petsc modules a file imports, as dotted names relative to the package."""
    here = path.relative_to(PACKAGE).with_suffix("").parts[:-1]
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.level:
            base = list(here[:len(here) - node.level + 1])
            out.add(".".join(base + ([node.module] if node.module else [])))
        elif isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("ancf_petsc"):
            out.add(node.module.removeprefix("ancf_petsc").lstrip("."))
    return out


def test_layers_import_downwards_only():
    """Kernels, material, geometry and constraints know no PETSc; solvers know neither the
    assembler, the model, I/O nor the runner (they get the problem handed in)."""
    for folder in ("elements", "material", "geometry"):
        for path in _modules(folder):
            assert "petsc4py" not in path.read_text(), path
    for path in _modules("solvers"):
        bad = {m for m in _imports(path) if m.split(".")[0] in ("io", "assembly", "model", "runner", "analyses",
                                                                  "probes", "cli")}
        assert not bad, (path, bad)


def test_scene_options_live_for_one_run(tmp_path, petsc_options):
    """The scene's [petsc] table and the solvers' defaults are in the options database
    during a run only; an option given before the run (the command line) stays and wins."""
    from ancf_petsc import runner
    petsc_options.setValue("snes_max_it", "30")
    before = petsc_options.getAll()
    scene = tmp_path / "s.toml"
    scene.write_text((RUNS / "sze_3_1_end_shear.toml").read_text() + "\n[petsc]\nsnes_atol = 1e-30\n")
    runner.run(scene, out_dir=tmp_path / "o", quiet=True, overrides=["body.strip.divisions=[4,1]",
                                                                        "analysis.steps=1"])
    import json
    used = json.loads((tmp_path / "o" / "run.json").read_text())["options"]
    assert used["snes_atol"] == "1e-30" and used["snes_max_it"] == "30" and used["ksp_type"] == "preonly"
    assert petsc_options.getAll() == before


def test_a_lone_process_starts_as_an_isolated_singleton_and_launched_ranks_keep_their_transport():
    """cli.py: ancf-petsc not started by a launcher skips Open MPI's singleton helper daemon
    and its probing of every transport (0.40 -> 0.07 s of MPI_Init here); a rank started by
    mpirun or srun keeps what the launcher and the site chose (ucx on a cluster), and an
    explicit setting always wins."""
    import os
    import subprocess
    import sys
    code = ("import os, ancf_petsc.cli; "
            "print(os.environ.get('OMPI_MCA_ess_singleton_isolated'), os.environ.get('OMPI_MCA_pml'))")
    clean = {k: v for k, v in os.environ.items() if not k.startswith(("OMPI_", "PMIX_", "PMI_", "SLURM_"))}

    def seen(**extra):
        proc = subprocess.run([sys.executable, "-c", code], env={**clean, **extra}, capture_output=True,
                              text=True, check=True)
        return proc.stdout.split()

    assert seen() == ["1", "ob1"]
    assert seen(OMPI_COMM_WORLD_SIZE="2") == ["None", "None"]
    assert seen(SLURM_STEP_ID="0") == ["None", "None"]
    assert seen(OMPI_MCA_pml="ucx") == ["1", "ucx"]


def test_nothing_cites_a_file_outside_the_repository():
    """The code, scripts, tests, README, CHANGES and docs cite in-repository files only (the first
    sketches DESIGN.md and SCENES.md lived beside the repository; docs/reference/scenes_contract.md
    is the copy)."""
    shared = "../" + "shared"           # (spelt apart: test_trust checks that no file names it)
    outside = ("DESIGN.md", "SCENES.md", shared)
    found = []
    files = [ROOT / "README.md", ROOT / "CHANGES.md", *sorted(PACKAGE.rglob("*.py")),
             *sorted((ROOT / "scripts").iterdir()), *sorted((ROOT / "tests").glob("*.py")),
             *sorted(p for p in (ROOT / "docs").rglob("*") if p.suffix in (".md", ".py")
                     and "_build" not in p.parts and "_generated" not in p.parts)]
    for path in files:
        if path.is_file() and path.name not in ("test_architecture.py", "test_trust.py"):
            for n, line in enumerate(path.read_text(errors="ignore").splitlines(), 1):
                # (the promises page may say that nothing reads the shared folder: its promise)
                found += [f"{path.relative_to(ROOT)}:{n}: {name}" for name in outside if name in line
                          and not (path.name == "promises.md" and name == shared)]
    assert not found, "\n".join(found)


def test_geometry_imports_no_io():
    """Geometry is below the scene reader: it may not import it (issue 31: no import circles)."""
    for path in _modules("geometry"):
        assert not {m for m in _imports(path) if m.split(".")[0] in ("io", "runner", "model", "solvers")}, path


def _module_imports(path):
    """The ancf_petsc modules a file imports anywhere (function-level imports included), as
    dotted names relative to the package; `from . import x` names the module x."""
    here = path.relative_to(PACKAGE).with_suffix("").parts
    package = here[:-1] if here[-1] != "__init__" else here[:-1]
    known = {".".join(q.relative_to(PACKAGE).with_suffix("").parts) for q in PACKAGE.rglob("*.py")}
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = list(package[:len(package) - node.level + 1])
                mod = ".".join(base + ([node.module] if node.module else []))
            elif node.module and node.module.startswith("ancf_petsc"):
                mod = node.module.removeprefix("ancf_petsc").lstrip(".")
            else:
                continue
            for alias in node.names:
                sub = f"{mod}.{alias.name}" if mod else alias.name
                out.add(sub if sub in known else mod)
    return {m for m in out if m in known and m != ".".join(here)}


def test_no_import_circles():
    """No module imports (directly or through others) a module that imports it back."""
    graph = {".".join(p.relative_to(PACKAGE).with_suffix("").parts): _module_imports(p) for p in PACKAGE.rglob("*.py")}
    cycles = []

    def visit(node, stack, seen):
        for nxt in graph.get(node, ()):
            if nxt in stack:
                cycles.append(" -> ".join(stack[stack.index(nxt):] + [nxt]))
            elif nxt not in seen:
                seen.add(nxt)
                visit(nxt, stack + [nxt], seen)

    for start in sorted(graph):
        visit(start, [start], {start})
    assert not cycles, "\n".join(sorted(set(cycles))[:10])


def _protocol_members(proto):
    return {n for n in vars(proto) if not n.startswith("_")} | set(getattr(proto, "__annotations__", {}))


def test_the_problems_have_every_member_of_their_interfaces(petsc_options):
    """At run time what tests/protocol_conformance.py states for mypy: an Assembler has every
    member of the three problem interfaces (attributes made in __init__ included), its
    measures those of PathMeasures, the analytic arc-length models those of ArcLengthProblem."""
    from petsc4py import PETSc

    from ancf_petsc.assembly.assembler import Assembler
    from ancf_petsc.runner import prepare
    from ancf_petsc.solvers import problem as interfaces
    from test_arclength import SeriesModel
    _, model = prepare(RUNS / "li2021_5_4_pendulum_plastic.toml", ["body.plate.divisions=[2,2]"])
    assembler = Assembler(model, PETSc.COMM_WORLD)
    for proto in (interfaces.StaticProblem, interfaces.ArcLengthProblem, interfaces.DynamicAssembly):
        missing = sorted(m for m in _protocol_members(proto) if not hasattr(assembler, m))
        assert not missing, (proto.__name__, missing)
    missing = sorted(m for m in _protocol_members(interfaces.PathMeasures) if not hasattr(assembler.measures, m))
    assert not missing, missing
    for model_ in (SeriesModel(), SeriesModel(0.25)):
        missing = sorted(m for m in _protocol_members(interfaces.ArcLengthProblem) if not hasattr(model_, m))
        assert not missing, missing
    assert len(_protocol_members(interfaces.DynamicAssembly)) >= 20


def test_the_solvers_are_typed_against_the_interfaces():
    """Every solver entry point names its problem by an interface of solvers/problem.py (the
    type checker then holds the solver to it), and no solver looks a member up by hasattr."""
    import inspect

    from ancf_petsc.solvers import alpha2, arclength, dynamic, newtonal, saddle, static
    entries = {static.run_static: "assembler", static.NewtonSolver.__init__: "assembler",
               arclength.run_arclength: "problem", arclength.ArcLength.__init__: "problem",
               newtonal.run_newtonal: "problem", dynamic.DynamicProblem.__init__: "assembler",
               saddle.SaddlePointSystem.__init__: "assembler"}
    for function, name in entries.items():
        annotation = inspect.signature(function).parameters[name].annotation
        assert getattr(annotation, "__module__", "") == "ancf_petsc.solvers.problem", (function, annotation)
    # the integrators are handed the run's DynamicProblem (built once by the analysis), itself
    # typed against DynamicAssembly
    for function in (dynamic.run_dynamic, alpha2.Alpha2.__init__):
        annotation = inspect.signature(function, eval_str=True).parameters["problem"].annotation
        assert annotation is dynamic.DynamicProblem, (function, annotation)
    for path in _modules("solvers"):
        assert "hasattr(" not in path.read_text(), path


def _attributes_made_outside_init(path):
    """{class: {attribute: method}} of self.X assignments outside __init__ to attributes
    that __init__ (or the class body, for dataclasses) does not make."""
    out = {}
    for cls in [n for n in ast.parse(path.read_text()).body if isinstance(n, ast.ClassDef)]:
        made, later = set(), {}
        made |= {t.target.id for t in cls.body if isinstance(t, ast.AnnAssign) and isinstance(t.target, ast.Name)}
        for fn in [n for n in cls.body if isinstance(n, ast.FunctionDef)]:
            for node in ast.walk(fn):
                targets = (node.targets if isinstance(node, ast.Assign)
                           else [node.target] if isinstance(node, (ast.AnnAssign, ast.AugAssign)) else [])
                for target in targets:
                    for e in (target.elts if isinstance(target, ast.Tuple) else [target]):
                        if isinstance(e, ast.Attribute) and isinstance(e.value, ast.Name) and e.value.id == "self":
                            (made.add(e.attr) if fn.name == "__init__" else later.setdefault(e.attr, fn.name))
        bad = {a: f for a, f in later.items() if a not in made}
        if bad:
            out[cls.name] = bad
    return out


def test_the_assembly_makes_its_attributes_in_init_and_no_class_grows_past_its_concern():
    """assembly/: every attribute is made in __init__ (none appears later behind hasattr), and
    no class has more than 22 methods (the Assembler had 35 before its measures moved to
    assembly/measures.py and its layout to assembly/layout.py; issue 31 asks ~20)."""
    for path in _modules("assembly"):
        assert not _attributes_made_outside_init(path), (path, _attributes_made_outside_init(path))
        for cls in [n for n in ast.parse(path.read_text()).body if isinstance(n, ast.ClassDef)]:
            methods = [n for n in cls.body if isinstance(n, ast.FunctionDef)]
            assert len(methods) <= 22, (path, cls.name, len(methods))
        assert "hasattr(" not in path.read_text(), path


def test_every_solver_failure_registers_by_deriving_from_analysis_failure():
    """The runner catches one class (exit 3); each solver's failure derives from it, so a new
    solver adds no line to the runner."""
    import importlib
    import inspect

    from ancf_petsc.solvers.records import AnalysisFailure
    failures = []
    for path in _modules("solvers"):
        module = importlib.import_module("ancf_petsc.solvers." + path.stem)
        failures += [c for n, c in vars(module).items() if inspect.isclass(c) and n.endswith("Failure")
                     and c.__module__ == module.__name__]
    failures = [c for c in failures if c is not AnalysisFailure]
    assert len(failures) >= 3 and all(issubclass(c, AnalysisFailure) for c in failures), failures
    for module in ("runner.py", "single_run.py", "sequence_runner.py"):
        text = (PACKAGE / module).read_text()
        assert not any(c.__name__ in text for c in failures), module


def test_every_module_declares_what_it_exports():
    """Each module of the package with public names lists them in __all__, and every name
    listed is there (issue 31: __all__ on the public modules)."""
    import importlib
    for path in sorted(PACKAGE.rglob("*.py")):
        if path.name == "__init__.py" or not path.read_text().strip():
            continue
        name = "ancf_petsc." + ".".join(path.relative_to(PACKAGE).with_suffix("").parts)
        module = importlib.import_module(name)
        exported = getattr(module, "__all__", None)
        assert exported is not None, name
        assert all(hasattr(module, n) for n in exported), (name, [n for n in exported if not hasattr(module, n)])


def test_the_type_checker_holds_the_solvers_and_the_api_strictly():
    """scripts/test runs mypy with pyproject's configuration: the solvers (typed against
    solvers/problem.py's Protocols) and the Python API are checked strictly (every function
    typed, no untyped call)."""
    import tomllib
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["mypy"]
    strict = [o for o in config["overrides"] if o.get("disallow_untyped_defs") and o.get("disallow_untyped_calls")]
    modules = {m for o in strict for m in o["module"]}
    assert {"ancf_petsc.solvers.*", "ancf_petsc.api"} <= modules
    assert "ancf_petsc" in config["files"]
    assert "mypy" in (ROOT / "scripts" / "test").read_text()


def _untyped_public_functions(path):
    """Module-level functions and methods of module-level classes, public by name (no leading
    underscore; dunders count), that lack an annotation on a parameter (self and cls aside)
    or on the return (__init__ aside).  Functions nested in others are their function's business."""
    tree = ast.parse(path.read_text())
    found = []

    def check(fn, owner):
        if fn.name.startswith("_") and not (fn.name.startswith("__") and fn.name.endswith("__")):
            return
        a = fn.args
        params = [*a.posonlyargs, *a.args, *a.kwonlyargs, *filter(None, (a.vararg, a.kwarg))]
        if owner and params and params[0].arg in ("self", "cls") and not any(
                isinstance(d, ast.Name) and d.id == "staticmethod" for d in fn.decorator_list):
            params = params[1:]
        # __init__ returns None by definition (mypy reads it so once a parameter is typed)
        returns_typed = fn.returns is not None or (fn.name == "__init__" and params)
        if not returns_typed or any(p.annotation is None for p in params):
            found.append(f"{path.relative_to(ROOT)}:{fn.lineno} {owner + '.' if owner else ''}{fn.name}")

    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            check(node, "")
        elif isinstance(node, ast.ClassDef) and not node.name.startswith("_"):
            for item in node.body:
                if isinstance(item, (ast.FunctionDef, ast.AsyncFunctionDef)):
                    check(item, node.name)
    return found


def test_every_public_function_is_typed():
    """Issue 31: the public functions of the package carry their types (mypy then checks their
    bodies and their callers); the solvers, the API and the assembly are held stricter by
    mypy itself (pyproject)."""
    untyped = [f for path in sorted((ROOT / "ancf_petsc").rglob("*.py")) for f in _untyped_public_functions(path)]
    assert not untyped, "\n".join(untyped)
