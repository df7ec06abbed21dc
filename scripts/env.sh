# Sourced by the project's scripts: OpenMPI as root on a 2-core machine, quiet numba cache.
export OMPI_ALLOW_RUN_AS_ROOT=1
export OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
export OMPI_MCA_rmaps_base_oversubscribe=1
# the same for Open MPI 5, whose launcher (PRRTE) ignores the name above and otherwise refuses
# more ranks than cores ("not enough slots"); Open MPI 4 ignores this one.  (Open MPI 5 reads
# the btl_vader_* names below as synonyms of its btl_sm_*; it has no singleton daemon to
# isolate and no parameter for the kill delay after a forwarded signal, 0.25 s fixed)
export PRTE_MCA_rmaps_default_mapping_policy=:oversubscribe
export OMPI_MCA_btl_vader_single_copy_mechanism=none
# one node: the ranks talk through shared memory (ob1 over vader), which Open MPI picks anyway after
# probing ucx/ofi/psm at MPI_Init for 0.2 s per rank (mpirun -n 2: 0.26 -> 0.05 s); ancf-petsc alone
# (no mpirun) sets this and an isolated singleton itself (cli.py)
export OMPI_MCA_pml=ob1
# Ctrl-C to mpirun (Open MPI 4): it sends the ranks SIGCONT at once, on which they stop after
# the step in progress (io/interrupt.py), then SIGTERM after this many seconds (a step still
# running is cut then, run.json says so) and SIGKILL after as many again; mpirun itself returns
# only after both waits.  Open MPI's default is 1 s; 3 leaves a loaded machine's slow step
# time to end whole, and the prompt comes back after 6 s (Open MPI 5 ignores this name and
# waits 0.25 s)
export OMPI_MCA_odls_base_sigkill_timeout=3
# one thread per MPI rank: the ranks are the parallelism
export OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1
