"""The path and energy measures of an assembled problem (an Assembler's `measures`).

What the arc length's accuracy bounds read (solvers/problem.PathMeasures: the plastic work
and the largest plastic strain increment of a trial increment) and the probes' quantities
as this rank's shares (sums or maxima over its elements and rigid bodies; probes.py
reduces all the shares of a step at once).  It reads the layout (layout.py) and this rank's
element blocks, nothing else of the assembler.
"""
from typing import Any, Collection, Optional

import numpy as np
from petsc4py import PETSc

from ..constraints import rigid
from ..elements.mass import angular_momentum as element_angular_momentum
from ..elements.mass import mass_and_weight
from ..elements.pressure import pressure_force, pressure_rule
from .reductions import mpi_max

__all__ = ["Measures"]


class Measures:
    def __init__(self, layout: Any, blocks: list[Any]) -> None:
        self.layout = layout
        self.blocks = blocks
        self.comm = layout.comm
        # what the angular momentum needs, built on its first use (dynamics probes only)
        self._element_mass: Any = None
        self._v_local: Any = None
        self._qd_ext: Any = None
        self._element_weight: Any = None
        self._rigid_mass: Any = None
        self._rigid_J: Any = None
        self._volume_rule: Any = None          # volume_change_share's quadrature and reference volumes

    def max_plastic_strain_share(self, bodies: Collection[str]) -> float:
        return max([lb.section.max_plastic_strain() for lb in self.blocks if lb.body in bodies] or [0.0])

    def max_plastic_strain(self, bodies: Collection[str]) -> float:
        return self.comm.tompi4py().allreduce(self.max_plastic_strain_share(bodies), op=mpi_max())

    def _momentum_arrays(self) -> list[Any]:
        """The elements' mass matrices (built on the first call, with a velocity work
        vector and the rigid bodies' masses and J)."""
        layout = self.layout
        if self._element_mass is None:
            pairs = [mass_and_weight(layout.X0_local, lb.ldofs, blk.scale, blk.material["density"] * blk.thickness)
                     for lb, blk in zip(self.blocks, layout.model.blocks)]
            self._element_mass = [m for m, _ in pairs]
            self._element_weight = [w for _, w in pairs]
            self._v_local = layout.q_local.duplicate()
            self._qd_ext = np.zeros_like(layout.q_ext)       # velocities, with the absent slot
            self._rigid_mass = np.array([rb.mass for rb in layout.rigid])
            self._rigid_J = np.array([rb.J for rb in layout.rigid]).reshape(-1, 3, 3)
        return self._element_mass

    def angular_momentum_share(self, x: PETSc.Vec, v: PETSc.Vec, bodies: Collection[str],
                               q: Optional[np.ndarray] = None) -> np.ndarray:
        """This rank's share of Σ ∫ρ r × ṙ about the origin over the named bodies: shells
        from the element mass (Σ_ab m_ab q_a × q̇_b per element), rigid bodies from their
        natural coordinates.  q: localize(x), if the caller has it."""
        layout = self.layout
        masses = self._momentum_arrays()
        L = np.zeros(3)
        shells = [(lb, m) for lb, m in zip(self.blocks, masses) if lb.body in bodies]
        if shells:
            q = layout.localize(x) if q is None else q
            layout.scatter.scatter(v, self._v_local, PETSc.InsertMode.INSERT_VALUES, PETSc.ScatterMode.FORWARD)
            self._qd_ext[:-1] = self._v_local.getArray(readonly=True)
            for lb, m in shells:
                L += element_angular_momentum(q, self._qd_ext, lb.ldofs, m)
        mine = [k for k, rb in enumerate(layout.rigid) if rb.name in bodies]
        if mine:
            xa, va = x.getArray(readonly=True), v.getArray(readonly=True)
            idx = layout.rigid_local[mine]
            L += rigid.angular_momentum(xa[idx], va[idx], self._rigid_mass[mine], self._rigid_J[mine]).sum(axis=0)
        return L

    def linear_momentum_share(self, v: PETSc.Vec, bodies: Collection[str]) -> np.ndarray:
        """This rank's share of Σ ∫ρ ṙ dA over the named bodies: shells Σ_t w_t Ẋ_t per element
        (w_t = ∫ρh S_t dA, slopes' functions included), rigid bodies m ṙ_b."""
        layout = self.layout
        self._momentum_arrays()
        p = np.zeros(3)
        shells = [(lb, w) for lb, w in zip(self.blocks, self._element_weight) if lb.body in bodies]
        if shells:
            layout.scatter.scatter(v, self._v_local, PETSc.InsertMode.INSERT_VALUES, PETSc.ScatterMode.FORWARD)
            self._qd_ext[:-1] = self._v_local.getArray(readonly=True)
            for lb, w in shells:
                Xdot = self._qd_ext[lb.ldofs].reshape(len(lb.ldofs), 12, 3)
                p += np.einsum("et,etl->l", w, Xdot)
        mine = [k for k, rb in enumerate(layout.rigid) if rb.name in bodies]
        if mine:
            va = v.getArray(readonly=True)
            p += (self._rigid_mass[mine, None] * va[layout.rigid_local[mine][:, :3]]).sum(axis=0)
        return p

    def dissipation(self, x: PETSc.Vec) -> float:
        """Plastic work of the increment from the committed state to x, all bodies (the
        arc length's retrace watch: elastic unloading dissipates nothing)."""
        q = self.layout.localize(x)
        local = sum(lb.trial_plastic_work(q) for lb in self.blocks)
        return self.comm.tompi4py().allreduce(local)

    def plastic_strain_increment(self, x: PETSc.Vec) -> float:
        """Largest effective plastic strain increment from the committed state to x over
        every layer point of every body (the arc length's accuracy bound)."""
        q = self.layout.localize(x)
        local = max([lb.trial_plastic_strain_increment(q) for lb in self.blocks] or [0.0])
        return self.comm.tompi4py().allreduce(local, op=mpi_max())

    def plastic_work_share(self, bodies: Collection[str]) -> float:
        return sum(lb.work_plastic for lb in self.blocks if lb.body in bodies)

    def volume_change_share(self, x: PETSc.Vec, bodies: Collection[str], q: Optional[np.ndarray] = None) -> float:
        """This rank's share of the change of (1/3)∫ r·n da over the bodies' surfaces since
        the reference: for a closed surface the change of the volume it encloses, for one whose
        edges stay put the volume it sweeps (n da = r_ξ × r_η dξ dη).  With r = S q the element
        integral is (1/3) q_eᵀ ∫ Sᵀ (r_ξ × r_η): a unit pressure's element forces
        (elements/pressure.py, exact by its 5 x 5 rule), so the volume is the work of that
        pressure's forces on the coordinates, divided by three."""
        q = self.layout.localize(x) if q is None else q
        if self._volume_rule is None:
            weights, tables = pressure_rule()
            self._volume_rule = (weights, tables, [_enclosed(self.layout.X0_local, lb, weights, tables)
                                                   for lb in self.blocks])
        weights, tables, reference = self._volume_rule
        return sum(_enclosed(q, lb, weights, tables) - v0 for lb, v0 in zip(self.blocks, reference)
                   if lb.body in bodies)

    def strain_energy_share(self, x: PETSc.Vec, bodies: Optional[Collection[str]] = None,
                            q: Optional[np.ndarray] = None) -> float:
        """This rank's share of the stored elastic energy at x (q: localize(x), if known)."""
        q = self.layout.localize(x) if q is None else q
        return sum(lb.strain_energy(q) for lb in self.blocks if bodies is None or lb.body in bodies)


def _enclosed(q: np.ndarray, lb: Any, weights: np.ndarray, tables: np.ndarray) -> float:
    """(1/3) Σ_e q_eᵀ f_e(q) of a local block, f_e the element forces of a unit pressure."""
    ne = lb.num_elements
    F = np.zeros((ne, 36))
    pressure_force(q, lb.ldofs, tables, lb.scale, weights, np.ones(ne), False, F, np.zeros((0, 36, 36)))
    return float(np.einsum("ei,ei->", q[lb.ldofs], F)) / 3.0
