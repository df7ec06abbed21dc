"""The parallel layout of an assembled problem: who owns what, and where each value goes.

One value built once per run from the model and the communicator (docs/architecture.md):
- ownership: the contiguous node range of this rank (nine coordinates a node; rigid bodies'
  natural coordinates after all shell nodes, on the last rank), its elements of each block;
- the coordinates its elements touch (`needed`) and the VecScatter that brings them, with an
  always-zero extra slot for the absent (out-of-plane) slots of in-plane bodies;
- the COO pattern of the tangent and its named slices: element blocks, edge moments, rigid
  bodies (12 x 12 each), the held coordinates' diagonal; the entries the held rows and (for
  the symmetric elimination) columns mask; the element-force slots and their local indices;
- the held coordinates of this rank and which of them are driven.

It holds no values of the evaluation (the Assembler's) and knows nothing of elements beyond
their global coordinate numbers.
"""
from typing import Any, Optional

import numpy as np
from petsc4py import PETSc

from .rigid_modes import rigid_body_modes

__all__ = ["Layout", "split"]


def split(n: int, size: int, rank: int) -> tuple[int, int]:
    """Contiguous [start, stop) of n items for `rank` of `size` (remainder to the first)."""
    base, extra = divmod(n, size)
    start = rank * base + min(rank, extra)
    return start, start + base + (1 if rank < extra else 0)


class Layout:
    def __init__(self, model: Any, comm: PETSc.Comm) -> None:
        self.comm = comm
        self.mpi = comm.tompi4py()
        size, rank = comm.getSize(), comm.getRank()
        self.model = model
        n0, n1 = split(model.num_nodes, size, rank)
        start, N = model.dof_start, model.ndofs
        last = rank == size - 1
        # rigid bodies' natural coordinates come after all shell nodes: the last rank owns them
        self.owned = (int(start[n0]), N if last else int(start[n1]))
        self.node_range = (n0, n1)
        self.rigid = model.rigid_bodies if last else []
        self.rigid_local = (np.array([rb.dofs for rb in self.rigid], np.int64).reshape(-1, 12) - self.owned[0])
        # pairs of rigid bodies a joint's quadratic equation couples: their Hessian's cross blocks
        self.rigid_pairs = model.joints.body_pairs() if last else []
        nloc = self.owned[1] - self.owned[0]

        # this rank's elements of each block and of each follower load (edge moments, follower pressures)
        self.element_ranges = [split(len(b.dofs), size, rank) for b in model.blocks]
        self.edge_ranges = [split(len(em.dofs), size, rank) for em in model.follower_loads]
        touched = ([b.dofs[slice(*r)].ravel() for b, r in zip(model.blocks, self.element_ranges)]
                   + [em.dofs[slice(*r)].ravel() for em, r in zip(model.follower_loads, self.edge_ranges)])
        needed = np.unique(np.concatenate(touched)) if touched else np.zeros(0, np.int64)
        self.needed = needed[needed >= 0]
        # absent (out-of-plane) slots of in-plane bodies read the extra last entry, always 0
        self.zero_slot = len(self.needed)
        self.q_ext = np.zeros(len(self.needed) + 1)
        self.X0_local = np.append(model.X0[self.needed], 0.0)
        # in-plane blocks: the element slots that exist (kernels fill all 36; these are kept)
        self.keep = [None if b.dimension == 3 else np.flatnonzero(b.dofs[0] >= 0) for b in model.blocks]

        self.x = PETSc.Vec().createMPI((nloc, N), comm=comm)
        self.q_local = PETSc.Vec().createSeq(len(self.needed), comm=PETSc.COMM_SELF)
        self.f_local = self.q_local.duplicate()
        is_needed = PETSc.IS().createGeneral(self.needed.astype(PETSc.IntType),  # type: ignore[arg-type]  # (an array)
                                             comm=PETSc.COMM_SELF)
        self.scatter = PETSc.Scatter().create(self.x, is_needed, self.q_local, None)

        # held coordinates: owned part, values at load factor 1
        con = model.constrained
        own = (con >= self.owned[0]) & (con < self.owned[1])
        self.con_local = (con[own] - self.owned[0]).astype(np.int64)
        self.con_disp = model.prescribed[own]
        self.con_ref = model.X0[con[own]]
        # prescribed motion (not only supports): the static Newton then measures its step by
        # the driven rows' reactions (driving_reactions), not by the constraint rows' weight
        self.prescribes_motion = bool(np.any(model.prescribed != 0.0))
        self.driven = self.con_local[self.con_disp != 0.0]
        self.free_rows = np.ones(nloc, bool)
        self.free_rows[self.con_local] = False
        # held coordinates' columns are zeroed too (a symmetric elimination, so that a
        # symmetric tangent gives a symmetric matrix and LDLᵀ applies) where that changes no
        # Newton correction: when no coordinate is prescribed to move, the held rows' residual
        # s (q - q̄) is zero at every iterate, so the corrections of held coordinates are zero
        # and their columns multiply zeros.  A prescribed increment needs its columns (the
        # tangent predictor K_fc Δq̄).  The results are those of the row elimination to round-off.
        self.symmetric_elimination = not np.any(model.prescribed) and not (
            model.V0 is not None and np.any(model.V0[con]))     # (a held coordinate that starts moving)
        (self.coo, self.diag_slice, self.masked, self.block_mat, self.edge_mat, self.rigid_slice, self.pair_slice,
         self.vec_local_index, self.vec_size, self.block_vec, self.edge_vec) = self._pattern(model, con[own], nloc, N)

    def rigid_motions(self) -> np.ndarray:
        """(6, owned) the rigid-body motions in this rank's coordinates (rigid_modes.py)."""
        return rigid_body_modes(self.model)[:, self.owned[0]:self.owned[1]]

    def local_index(self, g: np.ndarray) -> np.ndarray:
        """Indices into the rank's local (ghosted) array of global coordinates g (-1: the zero slot)."""
        return np.where(g >= 0, np.searchsorted(self.needed, np.maximum(g, 0)), self.zero_slot)

    def _pattern(self, model: Any, diag: np.ndarray, nloc: int, N: int) -> tuple[Any, ...]:
        """The COO pattern: element blocks, then edge moments, rigid bodies, held diagonals;
        the slices of each, the masked entries and the element-force slots (in __init__'s order)."""
        is_con = np.zeros(N, bool)
        is_con[model.constrained] = True
        row_parts: list[np.ndarray] = []
        col_parts: list[np.ndarray] = []
        vrow_parts: list[np.ndarray] = []
        element_dofs = [b.dofs[slice(*r)] for b, r in zip(model.blocks, self.element_ranges)]
        edge_dofs = [em.dofs[slice(*r)] for em, r in zip(model.follower_loads, self.edge_ranges)]
        for g, keep in zip(element_dofs, self.keep):
            g = g if keep is None else g[:, keep]
            k = g.shape[1]
            row_parts.append(np.repeat(g, k, axis=1).ravel())
            col_parts.append(np.tile(g, (1, k)).ravel())
            vrow_parts.append(g.ravel())
        for g in edge_dofs:
            row_parts.append(np.repeat(g, 36, axis=1).ravel())
            col_parts.append(np.tile(g, (1, 36)).ravel())
            vrow_parts.append(g.ravel())
        for rb in self.rigid:             # 12 x 12 per rigid body: mass, moment tangents, Φ Hessian
            row_parts.append(np.repeat(rb.dofs, 12))
            col_parts.append(np.tile(rb.dofs, 12))
        for a, b in self.rigid_pairs:      # 12 x 12 twice per coupled pair: rows a, columns b; rows b, columns a
            da, db = self.rigid[a].dofs, self.rigid[b].dofs
            row_parts += [np.repeat(da, 12), np.repeat(db, 12)]
            col_parts += [np.tile(db, 12), np.tile(da, 12)]
        row_parts.append(diag)
        col_parts.append(diag)
        rows = np.concatenate(row_parts).astype(PETSc.IntType)
        cols = np.concatenate(col_parts).astype(PETSc.IntType)
        coo = (rows, cols, (nloc, N))
        diag_slice = slice(rows.size - diag.size, rows.size)
        held = is_con[rows] | is_con[cols] if self.symmetric_elimination else is_con[rows]
        masked = np.flatnonzero(held)
        masked = masked[masked < diag_slice.start]
        # element tangents: (slice of the values, None for 3-D blocks whose kernels write them
        # in place, or the flat indices of the kept slots of an in-plane block's 36 x 36)
        off = 0
        block_mat = []
        for g, keep in zip(element_dofs, self.keep):
            k = 36 if keep is None else keep.size
            n = len(g) * k * k
            block_mat.append((slice(off, off + n), None if keep is None
                                   else (keep[:, None] * 36 + keep[None, :]).ravel()))
            off += n
        edge_mat = []
        for g in edge_dofs:
            edge_mat.append(slice(off, off + len(g) * 1296))
            off += len(g) * 1296
        rigid_slice = slice(off, off + 144 * len(self.rigid))
        pair_slice = slice(rigid_slice.stop, rigid_slice.stop + 288 * len(self.rigid_pairs))
        # element forces: slots in the value array, summed into the local array by bincount
        vrows = np.concatenate(vrow_parts) if vrow_parts else np.zeros(0, np.int64)
        vec_local_index = self.local_index(vrows)
        off = 0
        block_vec = []
        for g, keep in zip(element_dofs, self.keep):
            n = len(g) * (36 if keep is None else keep.size)
            block_vec.append((slice(off, off + n), keep))
            off += n
        edge_vec = []
        for g in edge_dofs:
            edge_vec.append(slice(off, off + len(g) * 36))
            off += len(g) * 36
        return (coo, diag_slice, masked, block_mat, edge_mat, rigid_slice, pair_slice, vec_local_index, vrows.size,
                block_vec, edge_vec)

    def coo_matrix(self, keep: Optional[np.ndarray] = None) -> PETSc.Mat:
        """A matrix preallocated on the COO pattern (on its entries `keep` only, if given)."""
        rows, cols, (nloc, N) = self.coo
        if keep is not None:
            rows, cols = rows[keep], cols[keep]
        A = PETSc.Mat().create(comm=self.comm)
        A.setSizes(((nloc, N), (nloc, N)), bsize=1)
        A.setType(PETSc.Mat.Type.AIJ)
        # copies: PETSc may reorder the index arrays it is given in place
        A.setPreallocationCOO(rows.copy(), cols.copy())
        return A

    def localize(self, x: PETSc.Vec) -> np.ndarray:
        """The coordinates this rank's elements touch, plus the always-zero absent slot."""
        self.scatter.scatter(x, self.q_local, PETSc.InsertMode.INSERT_VALUES, PETSc.ScatterMode.FORWARD)
        self.q_ext[:-1] = self.q_local.getArray(readonly=True)
        return self.q_ext

    def sum_into(self, values: np.ndarray, target: PETSc.Vec) -> None:
        """target := element values (in the force slots) summed into the global vector: one
        bincount into the rank's ghosted array, then the reverse scatter adds the ranks'
        (petsc4py has no Vec COO interface)."""
        summed = np.bincount(self.vec_local_index, weights=values, minlength=len(self.needed))
        self.f_local.setArray(summed)  # type: ignore[arg-type]  # (an array)
        target.zeroEntries()
        self.scatter.scatter(self.f_local, target, PETSc.InsertMode.ADD_VALUES, PETSc.ScatterMode.REVERSE)

    def owned_slots_of(self, nodes: Any, slot: int) -> np.ndarray:
        """Indices into the owned array of `slot` (0..8 of [r, r_u, r_v]) of the owned nodes
        among `nodes` that carry it."""
        d = self.model.node_dof[nodes, slot]
        d = d[(d >= self.owned[0]) & (d < self.owned[1])]
        return d - self.owned[0]

    def mean_selector(self, nodes: Any, slot: int) -> PETSc.Vec:
        """The vector c with cᵀq = mean of `slot` over `nodes` (displacement control)."""
        c = self.x.duplicate()
        c.zeroEntries()
        a = c.getArray()
        a[self.owned_slots_of(nodes, slot)] = 1.0 / len(nodes)
        c.setArray(a)  # type: ignore[arg-type]  # (an array)
        return c

    def global_sum(self, local: float) -> float:
        """Σ over ranks of a float (the one-rank case without MPI)."""
        return self.mpi.allreduce(local) if self.comm.getSize() > 1 else local
