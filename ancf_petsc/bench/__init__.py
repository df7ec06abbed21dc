"""The benchmark harness (scripts/bench; docs/benchmarks.md).

Each module of `sections/` is one section: a function that runs its cases and returns a
Markdown page, registered with `registry.section` together with its options and the tiny
setting the tests run it at (tests/test_bench_sections.py).  `harness` runs a scene (or a
peer) the way a user does, repeats runs alternately and reports medians with their spread,
and stamps each page with the commit, date, machine and whether the tree was clean;
`python -m ancf_petsc.bench SECTION ...` (scripts/bench) writes bench/SECTION.md.

Importing this package initialises neither PETSc nor MPI: Open MPI refuses the `mpirun` of
a process that has (the 2-rank cases), so sections that use PETSc in-process do it last.
"""
__all__: list[str] = []
