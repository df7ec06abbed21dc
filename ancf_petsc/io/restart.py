"""Restart checkpoints of dynamic runs (`ancf-petsc run SCENE --restart DIR`).

Written beside every field output step: each rank stores its owned state (q, q̇, q̈, the
acceleration-like a), the multipliers, the committed plastic history and plastic work of
its element blocks and the probes' running work integral in restart/rank<r>_step<k>.npz;
rank 0 then writes restart/state.json (step, time, next time step, counters, the field
steps written) atomically, and only then are older rank files removed, so an
interruption at any moment leaves one complete checkpoint.  Resuming needs the same
scene (t_end may grow) and the same number of ranks: the arrays are per rank.
"""
import json
import os
from pathlib import Path

import numpy as np


class RestartError(RuntimeError):
    pass


def _dir(out_dir):
    return Path(out_dir) / "restart"


def save(out_dir, comm, meta, arrays):
    d = _dir(out_dir)
    rank = comm.getRank()
    if rank == 0:
        d.mkdir(parents=True, exist_ok=True)
    comm.barrier()
    step = meta["step"]
    tmp = d / f"rank{rank}_step{step}.tmp.npz"
    np.savez(tmp, **arrays)
    os.replace(tmp, d / f"rank{rank}_step{step}.npz")
    comm.barrier()
    if rank == 0:
        t = d / "state.json.tmp"
        t.write_text(json.dumps({**meta, "ranks": comm.getSize()}, indent=1))
        os.replace(t, d / "state.json")
    comm.barrier()
    for f in d.glob(f"rank{rank}_step*.npz"):
        if f.name != f"rank{rank}_step{step}.npz":
            f.unlink(missing_ok=True)


def load(out_dir, comm):
    d = _dir(out_dir)
    try:
        meta = json.loads((d / "state.json").read_text())
    except (OSError, ValueError) as err:
        raise RestartError(f"--restart {out_dir}: no readable checkpoint ({d / 'state.json'}: {err})") from None
    if meta["ranks"] != comm.getSize():
        raise RestartError(f"--restart {out_dir}: the checkpoint was written by {meta['ranks']} rank(s); "
                           f"restart with mpirun -n {meta['ranks']}")
    f = d / f"rank{comm.getRank()}_step{meta['step']}.npz"
    try:
        with np.load(f) as z:
            arrays = {k: z[k] for k in z.files}
    except OSError as err:
        raise RestartError(f"--restart {out_dir}: {f}: {err}") from None
    return meta, arrays
