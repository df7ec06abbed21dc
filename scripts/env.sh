# Sourced by the project's scripts: OpenMPI as root on a 2-core machine, quiet numba cache.
export OMPI_ALLOW_RUN_AS_ROOT=1
export OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
export OMPI_MCA_rmaps_base_oversubscribe=1
export OMPI_MCA_btl_vader_single_copy_mechanism=none
# one node: the ranks talk through shared memory (ob1 over vader), which Open MPI picks anyway after
# probing ucx/ofi/psm at MPI_Init for 0.2 s per rank (mpirun -n 2: 0.26 -> 0.05 s); ancf-petsc alone
# (no mpirun) sets this and an isolated singleton itself (cli.py)
export OMPI_MCA_pml=ob1
# Ctrl-C to mpirun: it passes SIGTERM to the ranks and SIGKILLs them after this many seconds
# (Open MPI's default 1); a rank finishing its step, checkpoint and run.json on a loaded machine
# can need longer (io/interrupt.py), and a SIGKILL then leaves the run without its record
export OMPI_MCA_odls_base_sigkill_timeout=10
# one thread per MPI rank: the ranks are the parallelism
export OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1
