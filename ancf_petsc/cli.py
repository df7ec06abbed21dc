"""Command line: ancf-petsc {run, check, plot, export, verify} (docs/scenes_contract.md).

Arguments with a single leading dash belong to PETSc (-snes_monitor, -ksp_type gmres,
-log_view ...) and override the scene's [petsc] table; anything else unknown is an error.
"""
import argparse
import os
import signal
import sys
import threading
from typing import Any, Optional, Sequence

__all__ = ["StartupInterrupt", "main", "split_petsc_args"]

# one thread per MPI rank: threaded BLAS inside MUMPS otherwise spins on the cores the
# ranks need (measured: 2 of 3 CPU-minutes in system time on a 2-core machine).  Set
# before numpy/PETSc load their BLAS; an explicit environment setting wins.
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

# a process not started by a launcher (mpirun, srun) is an MPI singleton: Open MPI then
# starts a helper daemon and probes every transport layer (ucx, ofi, psm) at MPI_Init,
# 0.40 s of the 1.7 s a Sze §3.1 run takes on this machine; a process alone communicates
# with nobody, so neither is needed (0.07 s).  Launched ranks keep Open MPI's choices
# (on one node scripts/env.sh asks for OMPI_MCA_pml=ob1 too); explicit settings win.
_LAUNCHED = ("OMPI_COMM_WORLD_SIZE", "PMIX_RANK", "PMI_RANK", "PMI_SIZE", "SLURM_STEP_ID")


def _launched() -> bool:
    """Whether a launcher (mpirun, srun) started this process."""
    return any(var in os.environ for var in _LAUNCHED)


if not _launched():
    os.environ.setdefault("OMPI_MCA_ess_singleton_isolated", "1")
    os.environ.setdefault("OMPI_MCA_pml", "ob1")
    # every isolated singleton is job 0 and shares one session directory (/tmp/ompi.<host>.<uid>/
    # jf.0); the first of two lone runs to exit removes it, and Open MPI's shared-memory file
    # pointer component, queried at each MPI-IO file open (the HDF5 output), then printed
    # "mca_sharedfp_sm_component_file_query: Error, unable to open file for mmap" for every
    # field publication and checkpoint of the other (two scenes side by side, scripts/bench
    # stepping).  Nothing of ours uses shared file pointers: another component is as good.
    os.environ.setdefault("OMPI_MCA_sharedfp", "^sm")


def _lone_transport() -> bool:
    """A lone process talks only to itself: the loopback transport alone, for its own
    MPI_Init (Open MPI 5's shared-memory transport otherwise maps a segment file there,
    which a file-size limit, ulimit -f, refuses with a banner on stderr: seen on Debian 13,
    Open MPI 5.0.7).  Set just before MPI starts and taken back once it has (True: it was
    set here): unlike the settings above it would cut off the ranks of an mpirun that the
    process, or one that imported this module, starts later."""
    if _launched() or "OMPI_MCA_btl" in os.environ:
        return False
    os.environ["OMPI_MCA_btl"] = "self"
    return True


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="ancf-petsc",
        description="ANCF Kirchhoff-Love shells with layered plasticity on PETSc. "
                    "PETSc options (-snes_monitor, -ksp_type ..., -log_view) may follow any subcommand.",
        epilog="example: mpirun -n 2 ancf-petsc run runs/sze_3_1_end_shear.toml -snes_monitor")
    sub = p.add_subparsers(dest="command", required=True, metavar="{run,check,plot,export,verify}")
    r = sub.add_parser("run", help="run a scene and write history.csv, fields.h5/.xdmf, run.json")
    r.add_argument("scene", help="scene file (TOML)")
    r.add_argument("--out", help="output folder (default results/<scene stem>/)")
    r.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scene value by dotted path, value in TOML syntax (repeatable)")
    r.add_argument("--quiet", action="store_true", help="no progress lines")
    r.add_argument("--restart", metavar="DIR",
                   help="continue the dynamic run whose results are in DIR from its last checkpoint (written "
                        "with every field output step); same scene (t_end may grow), any number of ranks; "
                        "a sequence of analyses continues after the last analysis that finished")
    r.add_argument("--max-steps", type=int, metavar="N",
                   help="stop after N steps (a preview; exit 0, run.json says finished = false)")
    c = sub.add_parser("check", help="validate a scene and build its mesh without solving")
    c.add_argument("scene")
    c.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    pl = sub.add_parser("plot", help="plot history.csv columns of one or more result folders to a PNG")
    pl.add_argument("results", nargs="+", help="result folders (or history.csv files)")
    pl.add_argument("--x", required=True, help="column for the horizontal axis")
    pl.add_argument("--y", required=True, help="column for the vertical axis")
    pl.add_argument("--xscale", type=float, default=1.0)
    pl.add_argument("--yscale", type=float, default=1.0)
    pl.add_argument("--reference", help="CSV (comment line, header) with reference points to overlay")
    pl.add_argument("--ref-columns", default="0,1", help="x,y column indices of the reference CSV")
    pl.add_argument("--labels", help="comma-separated legend labels")
    pl.add_argument("--title", default="")
    pl.add_argument("-o", "--output", required=True, help="PNG file")
    ex = sub.add_parser("export", help="write a result folder's field states in a meshio format (.vtu + .pvd ...)")
    ex.add_argument("results", help="result folder (fields.h5 and fields.xdmf)")
    ex.add_argument("--format", default="vtu", help="a meshio file type: vtu (default, with a .pvd), vtk, xdmf, "
                                                    "exo, msh, ...")
    ex.add_argument("--out", help="folder for the files (default RESULTS/export)")
    v = sub.add_parser("verify", help="check that a result folder is whole: history rows, every field step and "
                                      "checkpoint against the digests recorded when they were written")
    v.add_argument("results", help="result folder")
    return p


def split_petsc_args(argv: Sequence[str]) -> tuple[list[str], list[str]]:
    """Separate PETSc options (single dash) and their values from our arguments."""
    ours, petsc = [], []
    i = 0
    while i < len(argv):
        a = argv[i]
        if a.startswith("-") and not a.startswith("--") and len(a) > 2 and not _is_number(a):
            petsc.append(a)
            if i + 1 < len(argv) and (not argv[i + 1].startswith("-") or _is_number(argv[i + 1])):
                petsc.append(argv[i + 1])
                i += 1
        else:
            ours.append(a)
        i += 1
    return ours, petsc


def _is_number(s: str) -> bool:
    try:
        float(s)
        return True
    except ValueError:
        return False


# read by PETSc only at finalisation (PetscFinalize), so never "used" during the run
_USED_AT_EXIT = ("log_view", "options_left", "memory_view", "malloc_dump", "objects_dump", "log_trace",
                 "info", "history", "help")


def _warn_unused(petsc_args: Sequence[str], rank: int) -> None:
    """Name command-line PETSc options that nothing queried (a typo, or the wrong prefix)."""
    from petsc4py import PETSc
    opts = PETSc.Options()
    unused = [a for a in petsc_args if a.startswith("-") and not _is_number(a)
              and not a.lstrip("-").startswith(_USED_AT_EXIT) and not opts.used(a.lstrip("-"))]
    if unused and rank == 0:
        print(f"ancf-petsc: warning: PETSc option(s) never used (misspelt? wrong prefix?): {' '.join(unused)}",
              file=sys.stderr)


def _refuse_a_bad_scene_early(args: argparse.Namespace) -> int | None:
    """A lone process (no launcher) reads and validates its scene before PETSc, MPI and the
    Numba kernels load: a refused scene answers in ~0.1 s, not ~1 s.  The same validation runs
    again in runner.prepare (which every rank of a launched run reaches: there one rank prints
    the refusal, after MPI_Init, as before).  Returns the exit status of a refusal, else None."""
    if args.command not in ("run", "check") or _launched():
        return None
    from .io.scene import SceneError
    from .io.sequence import load_any
    try:
        load_any(args.scene, args.set)
    except SceneError as err:
        print(f"ancf-petsc: error: {err}", file=sys.stderr)
        return 2                  # io/run_record.EXIT_INPUT (a module that loads PETSc)
    return None


class StartupInterrupt(BaseException):
    """SIGINT or SIGTERM before the run's own handlers (io/interrupt.py) are in place."""


def _interrupted_at_startup(signum: int, frame: Any) -> None:
    raise StartupInterrupt(signal.Signals(signum).name)


def main(argv: Optional[Sequence[str]] = None) -> int:
    """The command line; exit status (run.json's on a run: 0 done, 2 bad input, 3 stopped
    early, 4 internal error; 128 + the signal's number for one that came before the run
    began: nothing recorded, nothing written)."""
    argv = sys.argv[1:] if argv is None else argv
    main_thread = threading.current_thread() is threading.main_thread()
    previous = {s: signal.signal(s, _interrupted_at_startup) for s in (signal.SIGINT, signal.SIGTERM)} \
        if main_thread else {}
    try:
        return _main(argv)
    except StartupInterrupt as sig:
        print(f"ancf-petsc: stopped by {sig} outside the steps of a run (before it began: nothing written)",
              file=sys.stderr)
        return 128 + signal.Signals[str(sig)].value
    finally:
        for s, h in previous.items():
            signal.signal(s, h)


def _main(argv: Sequence[str]) -> int:
    ours, petsc_args = split_petsc_args(argv)
    parser = _parser()
    args = parser.parse_args(ours)
    if getattr(args, "max_steps", None) is not None and args.max_steps < 1:
        parser.error(f"--max-steps must be at least 1 (got {args.max_steps})")
    if args.command == "plot":
        from .plot import plot_histories
        plot_histories(args)
        return 0
    if args.command == "verify":
        from .io.verify import NotAResultsFolder, verify
        try:
            problems, notes = verify(args.results)
        except NotAResultsFolder as err:
            print(f"ancf-petsc: error: {err}", file=sys.stderr)
            return 2
        for line in notes:
            print(f"{args.results}: {line}")
        for line in problems:
            print(f"ancf-petsc: damaged: {line}", file=sys.stderr)
        print(f"{args.results}: {'whole' if not problems else f'{len(problems)} problem(s)'}")
        return 1 if problems else 0
    if args.command == "export":
        from .io.export import ExportError, export
        try:
            files = export(args.results, args.format, args.out)
        except ExportError as err:
            print(f"ancf-petsc: error: {err}", file=sys.stderr)
            return 2
        print(f"{len(files)} files in {files[0].parent}" if files else "nothing to export")
        return 0
    refused = _refuse_a_bad_scene_early(args)
    if refused is not None:
        return refused
    lone = _lone_transport()
    import petsc4py
    petsc4py.init([sys.argv[0]] + petsc_args)
    from petsc4py import PETSc
    if lone:                                  # (read by MPI_Init, which has run)
        del os.environ["OMPI_MCA_btl"]
    from .io.run_record import EXIT_INPUT, EXIT_INTERNAL, EXIT_STEP, InternalError, OutputStopped, ResultInDoubt, RunFailed
    from .runner import INPUT_ERRORS, check, run
    rank = PETSc.COMM_WORLD.getRank()
    try:
        if args.command == "check":
            model, analyses = check(args.scene, args.set)
            if rank == 0:
                print(f"{args.scene}: ok ({model.ndofs} coordinates, "
                      f"{sum(len(b.dofs) for b in model.blocks)} elements, "
                      f"{len(model.constrained)} constrained coordinates"
                      + (f", {analyses} analyses" if analyses > 1 else "") + ")")
            return 0
        run(args.scene, args.out, args.set, quiet=args.quiet, restart=args.restart, step_limit=args.max_steps)
        _warn_unused(petsc_args, rank)
        return 0
    except INPUT_ERRORS as err:
        if rank == 0:
            print(f"ancf-petsc: error: {err}", file=sys.stderr)
        # a refused run read none of its options: PETSc's list of unused ones at exit would
        # only bury the one line that names the cause
        PETSc.Options().setValue("options_left", "0")
        return EXIT_INPUT
    except RunFailed as err:
        if rank == 0:
            what = "ended, but its result is in doubt" if isinstance(err, ResultInDoubt) else "stopped early"
            print(f"ancf-petsc: the analysis {what}: {err}", file=sys.stderr)
        if isinstance(err, OutputStopped):
            # the record is written on every rank; PetscFinalize would close the HDF5 file
            # whose write failed, which can crash HDF5 (io/run_record.OutputStopped)
            PETSc.COMM_WORLD.barrier()
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(EXIT_STEP)
        return EXIT_STEP
    except InternalError as err:
        if rank == 0:
            print(f"ancf-petsc: internal error: {err} (traceback in {err.log})", file=sys.stderr)
        return EXIT_INTERNAL
    except Exception as err:       # before any result folder exists (check, set-up of the options)
        import tempfile
        import traceback
        fd, path = tempfile.mkstemp(prefix="ancf-petsc-error-", suffix=".log")
        with os.fdopen(fd, "w") as f:
            f.write("".join(traceback.format_exception(err)))
        print(f"ancf-petsc: internal error: {type(err).__name__}: {err} (traceback in {path})".splitlines()[0],
              file=sys.stderr)
        return EXIT_INTERNAL


if __name__ == "__main__":
    sys.exit(main())
