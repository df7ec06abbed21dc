"""Distributed assembly into PETSc objects (docs/architecture.md).

Elements of each block are split in contiguous chunks over the ranks; nodes (nine
coordinates each) likewise define the PETSc ownership of vectors and matrix rows.
Each rank gathers the coordinates its elements touch through one VecScatter, runs the
Numba kernels on whole arrays, and hands the element arrays to PETSc's COO interface
(`setPreallocationCOO` once, `setValuesCOO` per evaluation) with no per-element Python.

Constrained coordinates (fix/prescribe) replace their equations: residual rows read
q - q̄(λ), Jacobian rows are those of the identity; their columns stay where a
coordinate is prescribed to move, and are zeroed otherwise (a symmetric elimination,
exact there, which lets a symmetric tangent be factored by LDLᵀ).  Newton then
starts from the last converged state and its first iteration is the tangent predictor
of the prescribed increment (K_ff Δq_f = -R_f - K_fc Δq̄): jumping the prescribed
coordinates first would strain the elements next to them far beyond the final state
(and into spurious plasticity).  The residual before the replacement is kept: at
constrained coordinates it is the support reaction F_int - λ F_ext.
"""
import math

import numpy as np
from petsc4py import PETSc

from ..constraints import rigid
from ..elements.mass import mass_and_weight

from .local import LocalEdgeMoment, make_local_block
from .measures import Measures

__all__ = ["Assembler", "split"]


def split(n, size, rank):
    """Contiguous [start, stop) of n items for `rank` of `size` (remainder to the first)."""
    base, extra = divmod(n, size)
    start = rank * base + min(rank, extra)
    return start, start + base + (1 if rank < extra else 0)


class Assembler:
    def __init__(self, model, comm=None):
        self.comm = comm or PETSc.COMM_WORLD
        self._mpi = self.comm.tompi4py()
        self.model = model
        size, rank = self.comm.getSize(), self.comm.getRank()
        n0, n1 = split(model.num_nodes, size, rank)
        start = model.dof_start
        N = model.ndofs
        last = rank == size - 1
        # rigid bodies' natural coordinates come after all shell nodes: the last rank owns them
        self.owned = (int(start[n0]), N if last else int(start[n1]))
        self.node_range = (n0, n1)
        self.rigid = model.rigid_bodies if last else []
        self.rigid_local = (np.array([rb.dofs for rb in self.rigid], np.int64).reshape(-1, 12) - self.owned[0])
        self.moments = [(k, np.asarray(v, float)) for k, v, _ in model.moments] if last else []
        self.moment_factors = np.ones(len(model.moments))     # φ_k(t) of each moment (dynamics sets them)
        # each moment's vector in the row of its body: the bodies' total moments are φ(t) @ this
        self._moment_by_body = np.zeros((len(model.moments), len(self.rigid), 3))
        for k, (b, m) in enumerate(self.moments):
            self._moment_by_body[k, b] = m
        self._body_moments = self._moment_by_body.sum(axis=0)            # (at φ = 1)
        nloc = self.owned[1] - self.owned[0]

        # this rank's elements and edge loads
        # this rank's elements of each block: [start, stop) in the block's element order
        self.element_ranges = [split(len(b.dofs), size, rank) for b in model.blocks]
        parts = [(b, np.arange(*r)) for b, r in zip(model.blocks, self.element_ranges)]
        edge_parts = [(em, np.arange(*split(len(em.dofs), size, rank))) for em in model.edge_moments]
        touched = [b.dofs[el].ravel() for b, el in parts] + [em.dofs[el].ravel() for em, el in edge_parts]
        needed = np.unique(np.concatenate(touched)) if touched else np.zeros(0, np.int64)
        self.needed = needed[needed >= 0]
        # absent (out-of-plane) slots of in-plane bodies read the extra last entry, always 0
        self._zero_slot = len(self.needed)

        def g2l(g):
            return np.where(g >= 0, np.searchsorted(self.needed, np.maximum(g, 0)), self._zero_slot)
        self.q_ext = np.zeros(len(self.needed) + 1)
        X0_local = np.append(model.X0[self.needed], 0.0)
        self.blocks = [make_local_block(b, el, g2l, X0_local) for b, el in parts]
        self.edge_moments = [LocalEdgeMoment(g2l(em.dofs[el]), em.dofs[el], em.across[el], em.ds[el],
                                             float(np.linalg.norm(em.moment)), em.basis)
                             for em, el in edge_parts]
        # in-plane blocks: the element slots that exist (kernels fill all 36; these are kept)
        self._keep = [None if b.dimension == 3 else np.flatnonzero(b.dofs[0] >= 0) for b, _ in parts]

        # PETSc objects
        self.x = PETSc.Vec().createMPI((nloc, N), comm=self.comm)
        self.X0 = self.x.duplicate()
        self.X0.setArray(model.X0[self.owned[0]:self.owned[1]])
        self.force_ref = self.x.duplicate()
        self.force_ref.setArray(model.force_ref[self.owned[0]:self.owned[1]])
        self.reaction = self.x.duplicate()
        self.q_local = PETSc.Vec().createSeq(len(self.needed), comm=PETSc.COMM_SELF)
        is_needed = PETSc.IS().createGeneral(self.needed.astype(PETSc.IntType), comm=PETSc.COMM_SELF)
        self.scatter = PETSc.Scatter().create(self.x, is_needed, self.q_local, None)

        # constraints: owned part, values at load factor 1
        con = model.constrained
        own = (con >= self.owned[0]) & (con < self.owned[1])
        self.con_local = (con[own] - self.owned[0]).astype(np.int64)
        self.con_disp = model.prescribed[own]
        self.con_ref = model.X0[con[own]]
        # prescribed motion (not only supports): the static Newton then measures its step by
        # the driven rows' reactions (driving_reactions), not by the constraint rows' weight
        self.prescribes_motion = bool(np.any(model.prescribed != 0.0))
        self._driven = self.con_local[self.con_disp != 0.0]
        self._free_rows = np.ones(self.owned[1] - self.owned[0], bool)
        self._free_rows[self.con_local] = False
        is_con = np.zeros(N, bool)
        is_con[con] = True

        # COO patterns: element blocks, then edge moments, then owned constraint diagonals
        rows, cols, vrows = [], [], []
        for lb, keep in zip(self.blocks, self._keep):
            g = lb.gdofs if keep is None else lb.gdofs[:, keep]
            k = g.shape[1]
            rows.append(np.repeat(g, k, axis=1).ravel())
            cols.append(np.tile(g, (1, k)).ravel())
            vrows.append(g.ravel())
        for em in self.edge_moments:
            rows.append(np.repeat(em.gdofs, 36, axis=1).ravel())
            cols.append(np.tile(em.gdofs, (1, 36)).ravel())
            vrows.append(em.gdofs.ravel())
        for rb in self.rigid:             # 12 x 12 per rigid body: mass, moment tangents, Φ Hessian
            rows.append(np.repeat(rb.dofs, 12))
            cols.append(np.tile(rb.dofs, 12))
        diag = con[own]
        rows.append(diag)
        cols.append(diag)
        rows = np.concatenate(rows).astype(PETSc.IntType)
        cols = np.concatenate(cols).astype(PETSc.IntType)
        self.mat_values = np.zeros(rows.size)
        self._diag_slice = slice(rows.size - diag.size, rows.size)
        self.mat_values[self._diag_slice] = 1.0
        # held coordinates: their rows become identity rows.  Their columns are zeroed too
        # (a symmetric elimination, so that a symmetric tangent gives a symmetric matrix and
        # LDLᵀ applies) where that changes no Newton correction: when no coordinate is
        # prescribed to move, the held rows' residual s (q - q̄) is zero at every iterate,
        # so the corrections of held coordinates are zero and their columns multiply
        # zeros.  A prescribed increment needs its columns (the tangent predictor K_fc Δq̄).
        # The results are those of the row elimination to round-off.
        self.symmetric_elimination = not np.any(model.prescribed) and not (
            model.V0 is not None and np.any(model.V0[con]))     # (a held coordinate that starts moving)
        held = is_con[rows] | is_con[cols] if self.symmetric_elimination else is_con[rows]
        self._masked = np.flatnonzero(held)
        self._masked = self._masked[self._masked < self._diag_slice.start]
        # element tangents are written by the kernels straight into mat_values (3-D
        # blocks), or gathered there from the kernels' 36x36 arrays (in-plane blocks)
        off = 0
        self._block_mat = []
        for lb, keep in zip(self.blocks, self._keep):
            k = 36 if keep is None else keep.size
            n = lb.num_elements * k * k
            sl = slice(off, off + n)
            if keep is None:
                lb.Ke = self.mat_values[sl].reshape(lb.num_elements, 36, 36)
                self._block_mat.append((sl, None))
            else:
                self._block_mat.append((sl, (keep[:, None] * 36 + keep[None, :]).ravel()))
            off += n
        self._edge_mat_offsets = []
        for em in self.edge_moments:
            n = len(em.gdofs) * 1296
            self._edge_mat_offsets.append(slice(off, off + n))
            off += n
        self.rigid_slice = slice(off, off + 144 * len(self.rigid))
        off += 144 * len(self.rigid)
        self._coo = (rows, cols, (nloc, N))
        self.J = self._coo_matrix()
        # the tangent is symmetric unless a section uses the approximate (Gerstmayr)
        # return, rows are replaced by constraints whose columns stay (a prescribed
        # displacement), or moments act on rigid bodies (follower terms)
        self.symmetric = (all(lb.section.symmetric for lb in self.blocks) and not model.moments
                          and (con.size == 0 or self.symmetric_elimination))
        self.J.setOption(PETSc.Mat.Option.SYMMETRIC, self.symmetric)
        # element forces: written by the kernels into vec_values, summed into the rank's
        # local (ghosted) array with one bincount, then added into the global vector by
        # the reverse scatter (petsc4py has no Vec COO interface)
        vrows = np.concatenate(vrows) if vrows else np.zeros(0, np.int64)
        self._vec_local_index = g2l(vrows)
        self.vec_values = np.zeros(vrows.size)
        self.f_local = self.q_local.duplicate()
        off = 0
        self._block_vec = []
        for lb, keep in zip(self.blocks, self._keep):
            n = lb.num_elements * (36 if keep is None else keep.size)
            sl = slice(off, off + n)
            if keep is None:
                lb.Fe = self.vec_values[sl].reshape(lb.num_elements, 36)
            self._block_vec.append((sl, keep))
            off += n
        self._edge_vec_offsets = []
        for em in self.edge_moments:
            n = len(em.gdofs) * 36
            self._edge_vec_offsets.append(slice(off, off + n))
            off += n
        self.event_assembly = PETSc.Log.Event("ANCFAssembly")
        self.con_scale = self._constraint_scale()
        self.mat_values[self._diag_slice] = self.con_scale
        # the arc length's path measures and the probes' quantities (assembly/measures.py)
        self.measures = Measures(self)

    def coo_pattern(self):
        """(rows, cols, (local rows, global size)) of the tangent's COO pattern, whose
        value arrays the evaluations fill (the saddle-point system extends it)."""
        return self._coo

    def _coo_matrix(self, keep=None):
        """A matrix preallocated on the COO pattern (on its entries `keep` only, if given)."""
        rows, cols, (nloc, N) = self._coo
        if keep is not None:
            rows, cols = rows[keep], cols[keep]
        A = PETSc.Mat().create(comm=self.comm)
        A.setSizes(((nloc, N), (nloc, N)), bsize=1)
        A.setType(PETSc.Mat.Type.AIJ)
        # copies: PETSc may reorder the index arrays it is given in place
        A.setPreallocationCOO(rows.copy(), cols.copy())
        return A

    def mass_values(self):
        """The constant consistent mass ∫ρh SᵀS dA (m ⊗ I3 per element) as values on the
        tangent's COO pattern (computed once per run); constrained rows are zero."""
        values = np.zeros_like(self.mat_values)
        X0_local = np.append(self.model.X0[self.needed], 0.0)
        for lb, block, (sl, flat) in zip(self.blocks, self.model.blocks, self._block_mat):
            ne = lb.num_elements
            m, _ = mass_and_weight(X0_local, lb.ldofs, block.scale, block.material["density"] * block.thickness)
            me = np.einsum("ets,lk->etlsk", m, np.eye(3)).reshape(ne, 1296)
            values[sl] = (me if flat is None else me[:, flat]).ravel()
        if self.rigid:
            values[self.rigid_slice] = np.concatenate([rb.M.ravel() for rb in self.rigid])
        values[self._masked] = 0.0
        values[self._diag_slice] = 0.0
        return values

    def with_held_diagonal(self, values, diagonal):
        """A copy of COO `values` whose held coordinates' identity rows carry `diagonal`
        (e.g. the mass matrix made regular for the initial acceleration)."""
        out = values.copy()
        out[self._diag_slice] = diagonal
        return out

    def add_rigid_values(self, values, block):
        """values += the rigid bodies' (nb, 12, 12) `block` on their slots of the pattern,
        held coordinates keeping their identity rows."""
        if self.rigid:
            values[self.rigid_slice] += np.asarray(block).ravel()
            values[self._masked] = 0.0
        return values

    def matrix_from_values(self, values, drop_zeros=False):
        """A new PETSc matrix on the tangent's pattern holding `values`; drop_zeros: on
        the pattern of the nonzero values only (the mass m ⊗ I3 fills a third of the
        tangent's pattern: its products, one per residual in dynamics, cost a third)."""
        keep = np.flatnonzero(values) if drop_zeros else None
        M = self._coo_matrix(keep)
        M.setValuesCOO(values if keep is None else values[keep], PETSc.InsertMode.INSERT_VALUES)
        M.assemble()
        return M

    def _constraint_scale(self):
        """Weight of the constraint rows: the mean |diagonal| of the reference tangent.

        Constraint rows read s (q - q̄) with Jacobian s I, so that their share of the
        residual norm is a force of the size the structure needs to follow the
        prescribed increment; with s = 1 a small prescribed step would give a first
        residual of a few length units and make Newton's relative tolerance unreachable."""
        total, count = 0.0, 0
        X0_local = np.append(self.model.X0[self.needed], 0.0)
        for lb, keep in zip(self.blocks, self._keep):
            lb.evaluate(X0_local, tangent=True)
            d = np.abs(np.diagonal(lb.Ke, axis1=1, axis2=2))
            d = d if keep is None else d[:, keep]
            total += d.sum()
            count += d.size
        mpi = self.comm.tompi4py()
        total, count = mpi.allreduce(total), mpi.allreduce(count)
        return total / count if count and total > 0 else 1.0

    # ------------------------------------------------------------------ state
    def localize(self, x):
        """The coordinates this rank's elements touch, plus the always-zero absent slot."""
        self.scatter.scatter(x, self.q_local, PETSc.InsertMode.INSERT_VALUES, PETSc.ScatterMode.FORWARD)
        self.q_ext[:-1] = self.q_local.getArray(readonly=True)
        return self.q_ext

    def _gather_forces(self):
        for lb, (sl, keep) in zip(self.blocks, self._block_vec):
            if keep is not None:
                self.vec_values[sl] = lb.Fe[:, keep].ravel()

    def _gather_tangents(self):
        for lb, (sl, flat) in zip(self.blocks, self._block_mat):
            if flat is not None:
                self.mat_values[sl] = lb.Ke.reshape(lb.num_elements, 1296)[:, flat].ravel()

    # ------------------------------------------------------------------ evaluation
    def _edge_moment_values(self, q, factor):
        """The edge moments' forces at q, times factor, into their slots of vec_values."""
        for em, sl in zip(self.edge_moments, self._edge_vec_offsets):
            fe, _ = em.evaluate(q, tangent=False)
            self.vec_values[sl] = factor * fe.ravel()

    def _sum_into(self, target):
        """target := the element values (vec_values) summed into the global vector: one
        bincount into the rank's ghosted array, then the reverse scatter adds the ranks'."""
        self.f_local.setArray(np.bincount(self._vec_local_index, weights=self.vec_values,
                                          minlength=len(self.needed)))
        target.zeroEntries()
        self.scatter.scatter(self.f_local, target, PETSc.InsertMode.ADD_VALUES, PETSc.ScatterMode.REVERSE)

    def set_moment_factors(self, factors):
        """The time functions' values φ_k(t) of the rigid bodies' moments (dynamics)."""
        self.moment_factors[:] = factors
        if self.moments:
            self._body_moments = np.einsum("k,kbi->bi", self.moment_factors, self._moment_by_body)

    def residual(self, x, f, load_factor, force=None, moduli=True):
        """f = F_int(x) - λ F_ext(x), constrained rows replaced by x - x̄.  force: the
        external force vector to use instead of λ F_ext (dynamics: F(t), with λ = 1
        for the prescribed rows).  moduli: also keep the section moduli at x for a
        tangent there (Newton's next step; a modified Newton rarely needs them)."""
        self.event_assembly.begin()
        q = self.localize(x)
        for lb in self.blocks:
            lb.evaluate(q, tangent=False, want_moduli=moduli)
        self._gather_forces()
        self._edge_moment_values(q, -load_factor)
        self._sum_into(self.reaction)
        if force is None:
            self.reaction.axpy(-load_factor, self.force_ref)
        else:
            self.reaction.axpy(-1.0, force)
        if self.moments:
            fm, _ = self.moment_forces(x, tangent=False)
            ra = self.reaction.getArray()
            np.subtract.at(ra, self.rigid_local.ravel(), fm.ravel())
            del ra
        self.reaction.copy(f)
        fa = f.getArray()
        xa = x.getArray(readonly=True)
        fa[self.con_local] = self.con_scale * (xa[self.con_local] - (self.con_ref + load_factor * self.con_disp))
        del fa
        self.event_assembly.end()

    def tangent_values(self, x, load_factor):
        """Evaluate the tangent at x into mat_values (COO order; constrained rows replaced)
        without assembling a matrix: the dynamic solvers combine it with the mass first."""
        self.event_assembly.begin()
        q = self.localize(x)
        for lb in self.blocks:
            lb.evaluate(q, tangent=True)
        self._gather_tangents()
        for em, sl in zip(self.edge_moments, self._edge_mat_offsets):
            _, ke = em.evaluate(q, tangent=True)
            self.mat_values[sl] = -load_factor * ke.ravel()
        if self.rigid:
            _, km = self.moment_forces(x)
            self.mat_values[self.rigid_slice] = -km.ravel()
        self.mat_values[self._masked] = 0.0
        self.event_assembly.end()
        return self.mat_values

    def moment_forces(self, x, tangent=True):
        """Generalised forces (nb, 12) of the moments on this rank's rigid bodies at x, scaled
        by their time functions, and their derivatives (nb, 12, 12; None unless tangent)
        (constraints/rigid.py)."""
        return rigid.moment_force(x.getArray(readonly=True)[self.rigid_local], self._body_moments, tangent)

    def jacobian(self, x, J, load_factor):
        self.tangent_values(x, load_factor)
        self.event_assembly.begin()
        J.setValuesCOO(self.mat_values, PETSc.InsertMode.INSERT_VALUES)
        J.assemble()
        self.event_assembly.end()

    def load_vector(self, x, v):
        """v = -∂R/∂λ at x: the external load at λ = 1 (edge moments at x) on free rows,
        s ū on prescribed rows (the tangent load of the arc-length method)."""
        self.event_assembly.begin()
        q = self.localize(x)
        self.vec_values[:] = 0.0
        self._edge_moment_values(q, 1.0)
        self._sum_into(v)
        v.axpy(1.0, self.force_ref)
        va = v.getArray()
        va[self.con_local] = self.con_scale * self.con_disp
        del va
        self.event_assembly.end()

    def force_scale(self, load_factor, force=None):
        """|λ F_ext| (or |force|) + |support reactions| after the last residual
        evaluation: the size of the forces in equilibrium, the yardstick of the arc-length
        convergence test (the constraint rows' weight would overstate it for displacement
        control)."""
        ra = self.reaction.getArray(readonly=True)
        fa = self.force_ref.getArray(readonly=True) if force is None else force.getArray(readonly=True)
        rc = ra[self.con_local]
        total = np.array([fa @ fa, rc @ rc])
        if self.comm.getSize() > 1:      # (buffer allreduce: called at every Newton iteration)
            self._mpi.Allreduce(total.copy(), total)
        scale = abs(load_factor) if force is None else 1.0
        return float(scale * np.sqrt(total[0]) + np.sqrt(total[1]))

    def driving_reactions(self):
        """This rank's reactions (internal minus external force) on the rows of prescribed
        motion, after the last residual evaluation: the force that drives a displacement-
        controlled step, as λ F_ext drives a load-controlled one."""
        return self.reaction.getArray(readonly=True)[self._driven].copy()

    def free_rows_norm(self, f):
        """|f| over the unconstrained rows (the residual forces; the constraint rows hold
        the weighted constraint violation instead)."""
        free = f.getArray(readonly=True)[self._free_rows]
        return math.sqrt(self.global_sum(float(free @ free)))

    def global_sum(self, local):
        """Σ over ranks of a float (the one-rank case without MPI)."""
        return self._mpi.allreduce(local) if self.comm.getSize() > 1 else local

    def arclength_metric(self):
        """Diagonal weights of the arc-length norm: 1 on position coordinates, a² on r_u and
        b² on r_v (a, b the parameter sizes of the body's elements), so every term is a
        squared length (slope times element size); the load factor does not enter
        (cylindrical constraint)."""
        w = np.ones(self.model.ndofs)
        nd = self.model.node_dof
        for mesh in self.model.meshes.values():
            a, b = mesh.element_size
            nodes = nd[mesh.node_offset:mesh.node_offset + mesh.num_nodes]
            for slots, value in ((slice(3, 6), a * a), (slice(6, 9), b * b)):
                d = nodes[:, slots]
                w[d[d >= 0]] = value
        m = self.x.duplicate()
        m.setArray(w[self.owned[0]:self.owned[1]])
        return m

    # ------------------------------------------------------------------ quantities
    def mean_selector(self, nodes, slot):
        """The vector c with cᵀq = mean of `slot` over `nodes` (displacement control)."""
        c = self.x.duplicate()
        c.zeroEntries()
        a = c.getArray()
        a[self.owned_slots_of(nodes, slot)] = 1.0 / len(nodes)
        c.setArray(a)
        return c

    def owned_slots_of(self, nodes, slot):
        """Indices into the owned array of `slot` (0..8 of [r, r_u, r_v]) of the owned nodes
        among `nodes` that carry it."""
        d = self.model.node_dof[nodes, slot]
        d = d[(d >= self.owned[0]) & (d < self.owned[1])]
        return d - self.owned[0]

    def commit(self, x):
        """A step converged at x: commit the plastic history of every section."""
        q = self.localize(x)
        for lb in self.blocks:
            if lb.section.layered:
                lb.commit(q)
