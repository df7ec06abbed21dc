"""Distributed assembly into PETSc objects (docs/architecture.md), on the Layout of layout.py.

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
from typing import Any, Optional, Sequence

import numpy as np
from petsc4py import PETSc

from ..constraints import rigid
from ..elements.mass import mass_and_weight
from ..model import FollowerPressure

from .histories import StaticHistories
from .layout import Layout, split
from .local import LocalEdgeMoment, LocalPressure, make_local_block
from .measures import Measures

__all__ = ["Assembler", "split"]


class Assembler:
    """The discrete problem on a Layout: residual, tangent, mass and loads as PETSc objects
    (solvers/problem.py's Protocols), the material history committed on converged states."""

    def __init__(self, model: Any, comm: Optional[PETSc.Comm] = None) -> None:
        comm = comm or PETSc.COMM_WORLD
        self.layout = layout = Layout(model, comm)
        self.model = model
        # what the solvers' Protocols read (solvers/problem.py), from the layout
        self.comm, self.x, self.owned = comm, layout.x, layout.owned
        self.rigid, self.rigid_local = layout.rigid, layout.rigid_local
        self.con_local, self.prescribes_motion = layout.con_local, layout.prescribes_motion
        self.rigid_motions = layout.rigid_motions
        last = comm.getRank() == comm.getSize() - 1
        self.moments = [(k, np.asarray(v, float)) for k, v, _ in model.moments] if last else []
        self.moment_factors = np.ones(len(model.moments))     # φ_k(t) of each moment (dynamics sets them)
        # each moment's vector in the row of its body: the bodies' total moments are φ(t) @ this
        self._moment_by_body = np.zeros((len(model.moments), len(self.rigid), 3))
        for k, (b, m) in enumerate(self.moments):
            self._moment_by_body[k, b] = m
        self._body_moments = self._moment_by_body.sum(axis=0)            # (at φ = 1)

        # this rank's elements and follower loads, reading the layout's local coordinates
        self.blocks = [make_local_block(b, np.arange(*r), layout.local_index, layout.X0_local)
                       for b, r in zip(model.blocks, layout.element_ranges)]
        self.follower_loads: list[Any] = []      # edge moments, then follower pressures (layout.edge_ranges' order)
        for load, r in zip(model.follower_loads, layout.edge_ranges):
            el = np.arange(*r)
            ldofs = layout.local_index(load.dofs[el])
            if isinstance(load, FollowerPressure):
                self.follower_loads.append(LocalPressure(ldofs, load.dofs[el], load.scale[el], load.pressure[el]))
            else:
                self.follower_loads.append(LocalEdgeMoment(ldofs, load.dofs[el], load.across[el], load.ds[el],
                                                           float(np.linalg.norm(load.moment)), load.basis))
        # φ_k(t) of each follower load (dynamics sets them in place; statics scale them by λ)
        self.follower_factors = np.ones(len(self.follower_loads))
        # statics: a load without a history follows the load factor; loads with one follow
        # φ_k(λ) (non-proportional loading, histories.py)
        self.histories = StaticHistories(model, layout)
        self.proportional, self.breakpoints = self.histories.proportional, self.histories.breakpoints

        self.X0 = self.x.duplicate()
        self.X0.setArray(model.X0[self.owned[0]:self.owned[1]])
        # where the analysis starts: the reference at rest, or the state and velocities the
        # analysis before left (a sequence, io/sequence.py; the runner sets them)
        self.start = self.X0.copy()
        self.start_velocity = (model.V0[self.owned[0]:self.owned[1]].copy() if model.V0 is not None
                               else np.zeros(self.owned[1] - self.owned[0]))
        self.force_ref = self.x.duplicate()
        self.force_ref.setArray(model.force_ref[self.owned[0]:self.owned[1]])
        self.reaction = self.x.duplicate()

        # the values on the layout's pattern: element tangents are written by the kernels
        # straight into mat_values (3-D blocks), or gathered there from the kernels' 36x36
        # arrays (in-plane blocks); element forces likewise into vec_values
        self.mat_values = np.zeros(layout.coo[0].size)
        self.mat_values[layout.diag_slice] = 1.0
        self.vec_values = np.zeros(layout.vec_size)
        for lb, (sl, flat), (vsl, keep) in zip(self.blocks, layout.block_mat, layout.block_vec):
            if flat is None:
                lb.Ke = self.mat_values[sl].reshape(lb.num_elements, 36, 36)
            if keep is None:
                lb.Fe = self.vec_values[vsl].reshape(lb.num_elements, 36)
        # the tangent is symmetric unless a section uses the approximate (Gerstmayr)
        # return, rows are replaced by constraints whose columns stay (a prescribed
        # displacement), or moments act on rigid bodies (follower terms)
        # or follower pressures act (their load stiffness is unsymmetric element by element)
        self.symmetric = (all(lb.section.symmetric for lb in self.blocks) and not model.moments
                          and not model.pressures
                          and (model.constrained.size == 0 or layout.symmetric_elimination))
        self._J: Optional[PETSc.Mat] = None
        self._mass_values: Optional[np.ndarray] = None      # made at the first mass_values()
        self.event_assembly = PETSc.Log.Event("ANCFAssembly")
        self.con_scale = self._constraint_scale()
        self.mat_values[layout.diag_slice] = self.con_scale
        # the arc length's path measures and the probes' quantities (assembly/measures.py)
        self.measures = Measures(layout, self.blocks)

    @property
    def J(self) -> PETSc.Mat:
        """The tangent's matrix on the COO pattern (statics, arc length, the eigen analyses and
        the mechanism check fill it), made when first asked for: dynamics factors the
        saddle-point system's own matrix (solvers/saddle.py) and never asks, which spares a
        whole matrix and PETSc's COO maps of it (about 3 GB at 10⁶ unknowns)."""
        if self._J is None:
            self._J = self.layout.coo_matrix()
            self._J.setOption(PETSc.Mat.Option.SYMMETRIC, self.symmetric)  # type: ignore[arg-type]  # (the stub's enum)
        return self._J

    def coo_pattern(self) -> tuple[Any, ...]:
        """(rows, cols, (local rows, global size)) of the tangent's COO pattern, whose
        value arrays the evaluations fill (the saddle-point system extends it)."""
        return self.layout.coo

    def mass_values(self) -> np.ndarray:
        """The constant consistent mass ∫ρh SᵀS dA (m ⊗ I3 per element) as values on the
        tangent's COO pattern, computed at the first call and shared (read-only) by every
        later one (the set-up's memory check and the integrator both ask); constrained rows
        are zero."""
        if self._mass_values is None:
            self._mass_values = self._consistent_mass_values()
            self._mass_values.flags.writeable = False
        return self._mass_values

    def _consistent_mass_values(self) -> np.ndarray:
        layout = self.layout
        values = np.zeros_like(self.mat_values)
        X0_local = layout.X0_local
        for lb, block, (sl, flat) in zip(self.blocks, self.model.blocks, layout.block_mat):
            ne = lb.num_elements
            m, _ = mass_and_weight(X0_local, lb.ldofs, block.scale, block.material["density"] * block.thickness)
            me = np.einsum("ets,lk->etlsk", m, np.eye(3)).reshape(ne, 1296)
            values[sl] = (me if flat is None else me[:, flat]).ravel()
        if self.rigid:
            values[layout.rigid_slice] = np.concatenate([rb.M.ravel() for rb in self.rigid])
        values[layout.masked] = 0.0
        values[layout.diag_slice] = 0.0
        return values

    def with_held_diagonal(self, values: np.ndarray, diagonal: float) -> np.ndarray:
        """A copy of COO `values` whose held coordinates' identity rows carry `diagonal`
        (e.g. the mass matrix made regular for the initial acceleration)."""
        out = values.copy()
        out[self.layout.diag_slice] = diagonal
        return out

    def add_rigid_values(self, values: np.ndarray, block: Any, pair_block: Any = None) -> np.ndarray:
        """values += the rigid bodies' (nb, 12, 12) `block` on their slots of the pattern (and
        the coupled pairs' (npairs, 2, 12, 12) cross blocks, layout.rigid_pairs' order), held
        coordinates keeping their identity rows."""
        if self.rigid:
            values[self.layout.rigid_slice] += np.asarray(block).ravel()
            if pair_block is not None and self.layout.rigid_pairs:
                values[self.layout.pair_slice] += np.asarray(pair_block).ravel()
            values[self.layout.masked] = 0.0
        return values

    def matrix_from_values(self, values: np.ndarray, drop_zeros: bool = False) -> PETSc.Mat:
        """A new PETSc matrix on the tangent's pattern holding `values`; drop_zeros: on
        the pattern of the nonzero values only (the mass m ⊗ I3 fills a third of the
        tangent's pattern: its products, one per residual in dynamics, cost a third)."""
        keep = np.flatnonzero(values) if drop_zeros else None
        M = self.layout.coo_matrix(keep)
        kept = values if keep is None else values[keep]
        M.setValuesCOO(kept, PETSc.InsertMode.INSERT_VALUES)  # type: ignore[arg-type]  # (an array)
        M.assemble()
        return M

    def _constraint_scale(self) -> float:
        """Weight of the constraint rows: the mean |diagonal| of the reference tangent.

        Constraint rows read s (q - q̄) with Jacobian s I, so that their share of the
        residual norm is a force of the size the structure needs to follow the
        prescribed increment; with s = 1 a small prescribed step would give a first
        residual of a few length units and make Newton's relative tolerance unreachable."""
        total, count = 0.0, 0
        X0_local = self.layout.X0_local
        for lb, keep in zip(self.blocks, self.layout.keep):
            lb.evaluate(X0_local, tangent=True)
            d = np.abs(np.diagonal(lb.Ke, axis1=1, axis2=2))
            d = d if keep is None else d[:, keep]
            total += d.sum()
            count += d.size
        mpi = self.comm.tompi4py()
        total, count = mpi.allreduce(total), mpi.allreduce(count)
        return total / count if count and total > 0 else 1.0

    # ------------------------------------------------------------------ evaluation
    def _follower_values(self, q: np.ndarray, factor: float) -> None:
        """The follower loads' forces at q, times factor and their φ_k, into their slots of vec_values."""
        for load, phi, sl in zip(self.follower_loads, self.follower_factors, self.layout.edge_vec):
            fe, _ = load.evaluate(q, tangent=False)
            self.vec_values[sl] = (factor * phi) * fe.ravel()

    def set_moment_factors(self, factors: Sequence[float]) -> None:
        """The time functions' values φ_k(t) of the rigid bodies' moments (dynamics)."""
        self.moment_factors[:] = factors
        if self.moments:
            self._body_moments = np.einsum("k,kbi->bi", self.moment_factors, self._moment_by_body)

    def residual(self, x: PETSc.Vec, f: PETSc.Vec, load_factor: float, force: Optional[PETSc.Vec] = None,
                 moduli: bool = True) -> None:
        """f = F_int(x) - λ F_ext(x), constrained rows replaced by x - x̄.  force: the
        external force vector to use instead of λ F_ext (dynamics: F(t), with λ = 1
        for the prescribed rows).  moduli: also keep the section moduli at x for a
        tangent there (Newton's next step; a modified Newton rarely needs them)."""
        self.event_assembly.begin()
        q = self.layout.localize(x)
        for lb in self.blocks:
            lb.evaluate(q, tangent=False, want_moduli=moduli)
        _gather_forces(self.blocks, self.layout.block_vec, self.vec_values)
        if force is None and not self.proportional:
            force = self.histories.at(load_factor, self.follower_factors)     # (the follower factors too)
        self._follower_values(q, -load_factor if self.proportional else -1.0)
        self.layout.sum_into(self.vec_values, self.reaction)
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
        held = self.layout.con_ref + load_factor * self.layout.con_disp
        fa[self.con_local] = self.con_scale * (xa[self.con_local] - held)
        del fa
        self.event_assembly.end()

    def tangent_values(self, x: PETSc.Vec, load_factor: float) -> np.ndarray:
        """Evaluate the tangent at x into mat_values (COO order; constrained rows replaced)
        without assembling a matrix: the dynamic solvers combine it with the mass first."""
        self.event_assembly.begin()
        q = self.layout.localize(x)
        for lb in self.blocks:
            lb.evaluate(q, tangent=True)
        _gather_tangents(self.blocks, self.layout.block_mat, self.mat_values)
        # (non-proportional statics: the factors φ_k(λ) the residual at this λ set; dynamics: λ = 1)
        scale = load_factor if self.proportional else 1.0
        for load, phi, sl in zip(self.follower_loads, self.follower_factors, self.layout.edge_mat):
            _, ke = load.evaluate(q, tangent=True)
            assert ke is not None                   # (asked for)
            self.mat_values[sl] = (-scale * phi) * ke.ravel()
        if self.rigid:
            _, km = self.moment_forces(x)
            self.mat_values[self.layout.rigid_slice] = -km.ravel()
        self.mat_values[self.layout.masked] = 0.0
        self.event_assembly.end()
        return self.mat_values

    def moment_forces(self, x: PETSc.Vec, tangent: bool = True) -> tuple[Any, ...]:
        """Generalised forces (nb, 12) of the moments on this rank's rigid bodies at x, scaled
        by their time functions, and their derivatives (nb, 12, 12; None unless tangent)
        (constraints/rigid.py)."""
        return rigid.moment_force(x.getArray(readonly=True)[self.rigid_local], self._body_moments, tangent)

    def jacobian(self, x: PETSc.Vec, J: PETSc.Mat, load_factor: float) -> None:
        self.tangent_values(x, load_factor)
        self.event_assembly.begin()
        J.setValuesCOO(self.mat_values, PETSc.InsertMode.INSERT_VALUES)  # type: ignore[arg-type]  # (an array)
        J.assemble()
        self.event_assembly.end()

    def load_vector(self, x: PETSc.Vec, v: PETSc.Vec, load_factor: Optional[float] = None) -> None:
        """v = -∂R/∂λ at x: the external load at λ = 1 (follower loads at x) on free rows,
        s ū on prescribed rows (the tangent load of the arc-length method); with a
        load_factor, the static external load at x and λ instead (λ F_ext, or the load
        groups' histories φ_k(λ) F_k: the probes' work)."""
        self.event_assembly.begin()
        q = self.layout.localize(x)
        self.vec_values[:] = 0.0
        history = load_factor is not None and not self.proportional
        if load_factor is not None and history:
            self.histories.at(load_factor, self.follower_factors)
        self._follower_values(q, 1.0)
        self.layout.sum_into(self.vec_values, v)
        if history:
            v.axpy(1.0, self.histories.force)
        else:
            v.axpy(1.0, self.force_ref)
            if load_factor is not None:
                v.scale(load_factor)
        va = v.getArray()
        va[self.con_local] = self.con_scale * self.layout.con_disp
        del va
        self.event_assembly.end()

    def force_scale(self, load_factor: float, force: Optional[PETSc.Vec] = None) -> float:
        """|λ F_ext| (or |force|) + |support reactions| after the last residual
        evaluation: the size of the forces in equilibrium, the yardstick of the arc-length
        convergence test (the constraint rows' weight would overstate it for displacement
        control)."""
        ra = self.reaction.getArray(readonly=True)
        if force is None and not self.proportional:
            force, load_factor = self.histories.force, 1.0
        fa = self.force_ref.getArray(readonly=True) if force is None else force.getArray(readonly=True)
        rc = ra[self.con_local]
        total = np.array([fa @ fa, rc @ rc])
        if self.comm.getSize() > 1:      # (buffer allreduce: called at every Newton iteration)
            self.layout.mpi.Allreduce(total.copy(), total)
        scale = abs(load_factor) if force is None else 1.0
        return float(scale * np.sqrt(total[0]) + np.sqrt(total[1]))

    def driving_reactions(self) -> np.ndarray:
        """This rank's reactions (internal minus external force) on the rows of prescribed
        motion, after the last residual evaluation: the force that drives a displacement-
        controlled step, as λ F_ext drives a load-controlled one."""
        return self.reaction.getArray(readonly=True)[self.layout.driven].copy()

    def free_rows_norm(self, f: PETSc.Vec) -> float:
        """|f| over the unconstrained rows (the residual forces; the constraint rows hold
        the weighted constraint violation instead)."""
        free = f.getArray(readonly=True)[self.layout.free_rows]
        return math.sqrt(self.global_sum(float(free @ free)))

    def global_sum(self, local: float) -> float:
        """Σ over ranks of a float (the one-rank case without MPI)."""
        return self.layout.global_sum(local)

    def arclength_metric(self) -> PETSc.Vec:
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
        m.setArray(w[self.owned[0]:self.owned[1]])  # type: ignore[arg-type]  # (an array)
        return m

    def commit(self, x: PETSc.Vec) -> None:
        """A step converged at x: commit the plastic history of every section."""
        q = self.layout.localize(x)
        for lb in self.blocks:
            if lb.section.layered:
                lb.commit(q)


# ---------------------------------------------------------------------- gathering
def _gather_forces(blocks: Sequence[Any], block_vec: Sequence[Any], vec_values: np.ndarray) -> None:
    """In-plane blocks' kept slots of their element forces into vec_values (the 3-D blocks'
    kernels write there in place)."""
    for lb, (sl, keep) in zip(blocks, block_vec):
        if keep is not None:
            vec_values[sl] = lb.Fe[:, keep].ravel()


def _gather_tangents(blocks: Sequence[Any], block_mat: Sequence[Any], mat_values: np.ndarray) -> None:
    """In-plane blocks' kept entries of their 36 x 36 element tangents into mat_values."""
    for lb, (sl, flat) in zip(blocks, block_mat):
        if flat is not None:
            mat_values[sl] = lb.Ke.reshape(lb.num_elements, 1296)[:, flat].ravel()
