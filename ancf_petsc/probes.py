"""Probe values for history.csv (docs/scenes_contract.md, [[probe]]), reduced over the ranks.

Energies (all relative to the reference state at rest):
- energy_kinetic ½ q̇ᵀMq̇; energy_strain the stored elastic energy (layers: of the
  elastic strains); work_plastic the dissipated plastic work (sections.py, trapezoidal);
- energy_potential of the gravity loads with time function 'constant', -F_gᵀ(q - q_0)
  (statics: at the current load factor, -λ F_gᵀ(q - q_0));
- work_external the work of every other load and of the supports (prescribed
  displacements in statics), accumulated over the steps by the trapezoidal rule
  ½(f_n + f_{n+1})·(q_{n+1} - q_n).  Joints to the ground and held coordinates do no work.
In dynamics kinetic + potential + strain + plastic work - external work stays constant
up to the integrator's (numerical) dissipation.
"""
from typing import Any, Optional, Protocol

import numpy as np
from petsc4py import PETSc

from .assembly.layout import Layout
from .assembly.measures import Measures
from .assembly.reductions import mpi_max
from .constraints import rigid

__all__ = ["COMPONENT", "ProbedProblem", "Probes"]

COMPONENT = {"x": 0, "y": 1, "z": 2}


class ProbedProblem(Protocol):
    """What the probes read of the assembled problem (assembly.assembler.Assembler is one)."""
    layout: Layout            # ownership, the rigid bodies' slots, held rows, local coordinates
    X0: PETSc.Vec             # the reference state
    reaction: PETSc.Vec       # the forces after the last residual (the held rows' reactions)
    measures: Measures        # energies, plastic work and strain, momenta as rank shares

    def load_vector(self, x: PETSc.Vec, v: PETSc.Vec, load_factor: Optional[float] = None, /) -> None:
        """v := the external load at x and λ in statics (the work of the loads)."""


class Probes:
    def __init__(self, scene: Any, model: Any, problem: ProbedProblem) -> None:
        self.problem = problem
        layout = self.layout = problem.layout
        self.mpi = layout.comm.tompi4py()
        self.items: list[tuple[Any, ...]] = []        # (name, quantity, rows or bodies, count or index, bodies)
        rigid_index = {rb.name: k for k, rb in enumerate(model.rigid_bodies)}
        for p in scene["probe"]:
            q = p["quantity"]
            rows = None
            if p["at"][0] in rigid_index and not q.startswith(("angular_momentum", "momentum")) and "." in q:
                # a rigid body's centre (r, u, v) or angular velocity, on the rank owning it
                k = rigid_index[p["at"][0]]
                here = [i for i, rb in enumerate(layout.rigid) if rb.name == p["at"][0]]
                self.items.append((p["name"], "rigid:" + q, here, k, set(p["at"])))
                continue
            if p["name"] in model.node_sets:
                nodes = model.node_sets[p["name"]]
                rows = layout.owned_slots_of(nodes, COMPONENT[q.split(".")[1]])
                count = len(nodes)
            else:
                count = 1
            bodies = {sel.split(":", 1)[0] for sel in p["at"]}
            self.items.append((p["name"], q, rows, count, bodies))
        lo, hi = layout.owned
        self.gravity = model.gravity[lo:hi] if model.gravity is not None else np.zeros(hi - lo)
        self.x0 = problem.X0.getArray(readonly=True).copy()
        self._track_work = any(q == "work_external" for _, q, *_ in self.items)
        self._wants_constraints = any(q == "constraint_residual" for _, q, *_ in self.items)
        self._work = 0.0
        self._prev: Optional[tuple[Any, Any]] = None     # (q, f) of the last step, for work_external
        self._fvec = layout.x.duplicate()
        self._reaction = layout.x.duplicate()

    def checkpoint_chunks(self) -> dict[str, np.ndarray]:
        """The running work integral for a checkpoint (io/restart.py): the sum on rank 0,
        the last step's owned coordinates and forces in the global order."""
        first = self.layout.comm.getRank() == 0
        out = {"probe_work": np.array([self._work] if first else [])}
        if self._track_work and self._prev is not None:
            out["probe_prev_q"], out["probe_prev_f"] = self._prev
        return out

    def restore(self, checkpoint: Any) -> None:
        self._work = float(checkpoint.read("probe_work", None)[0])
        if self._track_work:
            n = self.x0.size
            self._prev = (checkpoint.read("probe_prev_q", n), checkpoint.read("probe_prev_f", n))

    @property
    def names(self) -> list[str]:
        return [name for name, *_ in self.items]

    def _external_force(self, x, load_factor, dynamics, time):
        """The non-potential generalised external force on the owned rows."""
        asm, f = self.problem, self._fvec
        if dynamics is not None:
            dynamics.external_force(time, f, x)
            fa = f.getArray()
            fa -= self.gravity
        else:
            asm.load_vector(x, f, load_factor)
            fa = f.getArray()
            fa -= load_factor * self.gravity
            con = self.layout.con_local
            fa[con] = asm.reaction.getArray(readonly=True)[con]
        out = fa.copy()
        del fa
        return out

    def _work_share(self, x, load_factor, dynamics, time):
        """This rank's share of the external work of the last step (trapezoidal rule); the
        last step's (q, f) move on."""
        xa = x.getArray(readonly=True)
        if self._prev is None:
            f0 = self._external_force(self.problem.X0, 0.0, dynamics, 0.0) if dynamics is not None \
                else np.zeros_like(self.x0)
            self._prev = (self.x0, f0)
        f = self._external_force(x, load_factor, dynamics, time)
        q_prev, f_prev = self._prev
        share = float(0.5 * np.dot(f + f_prev, xa - q_prev))
        self._prev = (xa.copy(), f)
        return share

    def reactions(self, dynamics: Any) -> np.ndarray:
        """Support forces on the bodies: the eliminated rows' reactions at held coordinates,
        plus the joints' -Φ_qᵀλ in dynamics (zero elsewhere)."""
        r = self._reaction
        if dynamics is not None:
            dynamics.joint_reaction(r)
        else:
            r.zeroEntries()
        ra = r.getArray()
        con = self.layout.con_local
        ra[con] += self.problem.reaction.getArray(readonly=True)[con]
        del ra
        return r.getArray(readonly=True)

    def _rigid_value(self, quantity, body, xa, dynamics):
        kind, comp = quantity.split(".")
        idx = self.layout.rigid_local[body]
        c = COMPONENT[comp]
        if kind == "r":
            return xa[idx[c]]
        if kind == "u":
            return xa[idx[c]] - self.x0[idx[c]]
        va = dynamics.v.getArray(readonly=True)
        if kind == "v":
            return va[idx[c]]
        return rigid.angular_velocity(xa[idx][None], va[idx][None])[0, c]     # omega

    def values(self, x: PETSc.Vec, load_factor: float, dynamics: Any = None,
               time: Optional[float] = None) -> np.ndarray:
        """Probe values after a converged step (call once per step: work_external accumulates).

        Every rank computes its shares (sums over its elements, bodies and rows; maxima for
        eps_p_max), and one sum- and at most one max-reduction complete them all: the probes
        are evaluated at every step (history.csv has a row per step), and on 2 ranks each
        collective waited for the slower rank (issue "fast stepping")."""
        asm = self.problem
        xa = x.getArray(readonly=True)
        n = len(self.items)
        joints = dynamics.joints if dynamics is not None else None
        m = joints.count if joints is not None and self._wants_constraints else 0
        # the sum buffer: one slot per probe (three for an angular momentum), the step's
        # external work, the constraint equations' shares
        shares = np.zeros(n + 3 * n + 1 + m)
        maxima = np.zeros(n)
        has_max = False
        q = None
        ra = None
        momenta = {}
        for k, (name, qty, rows, count, bodies) in enumerate(self.items):
            if qty == "load_factor":
                shares[k] = load_factor if self.layout.comm.getRank() == 0 else 0.0
            elif qty == "energy_strain":
                if q is None:
                    q = self.layout.localize(x)
                shares[k] = asm.measures.strain_energy_share(x, bodies, q=q)
            elif qty == "volume_change":
                if q is None:
                    q = self.layout.localize(x)
                shares[k] = asm.measures.volume_change_share(x, bodies, q=q)
            elif qty == "eps_p_max":
                maxima[k] = asm.measures.max_plastic_strain_share(bodies)
                has_max = True
            elif qty == "energy_kinetic":
                shares[k] = dynamics.kinetic_energy_share()
            elif qty == "work_plastic":
                shares[k] = asm.measures.plastic_work_share(bodies)
            elif qty in ("work_external", "constraint_residual"):
                pass                                       # from the reduced shares below
            elif qty.startswith("rigid:"):
                if rows:                                   # this rank owns the body
                    shares[k] = self._rigid_value(qty[6:], rows[0], xa, dynamics)
            elif qty.startswith("angular_momentum."):
                key = ("angular", *sorted(bodies))
                if key not in momenta:          # once per body set for its three components
                    if q is None:
                        q = self.layout.localize(x)
                    momenta[key] = asm.measures.angular_momentum_share(x, dynamics.v, bodies, q=q)
                shares[n + 3 * k:n + 3 * k + 3] = momenta[key]
            elif qty.startswith("momentum."):
                key = ("linear", *sorted(bodies))
                if key not in momenta:
                    momenta[key] = asm.measures.linear_momentum_share(dynamics.v, bodies)
                shares[n + 3 * k:n + 3 * k + 3] = momenta[key]
            elif qty == "energy_potential":
                scale = 1.0 if dynamics is not None else load_factor
                shares[k] = -scale * float(np.dot(self.gravity, xa - self.x0))
            else:
                kind = qty.split(".")[0]
                idx = rows
                if kind == "u":
                    shares[k] = (xa[idx] - self.x0[idx]).sum() / count       # mean over the set
                elif kind == "r":
                    shares[k] = xa[idx].sum() / count
                elif kind == "reaction":
                    if ra is None:
                        ra = self.reactions(dynamics)
                    shares[k] = ra[idx].sum()                                # total over the set
                elif kind == "v":
                    shares[k] = dynamics.v.getArray(readonly=True)[idx].sum() / count
        if self._track_work:
            shares[4 * n] = self._work_share(x, load_factor, dynamics, time)
        if m and joints is not None:
            shares[4 * n + 1:] = joints.residual_share(xa)
        if self.layout.comm.getSize() > 1:
            self.mpi.Allreduce(shares.copy(), shares)
            if has_max:
                self.mpi.Allreduce(maxima.copy(), maxima, op=mpi_max())
        self._work += shares[4 * n]
        total = shares[:n].copy()
        for k, (name, qty, rows, count, bodies) in enumerate(self.items):
            if qty == "eps_p_max":
                total[k] = maxima[k]
            elif qty == "work_external":
                total[k] = self._work
            elif qty == "constraint_residual":
                total[k] = float(np.abs(shares[4 * n + 1:]).max()) if m else 0.0
            elif qty.startswith(("angular_momentum.", "momentum.")):
                total[k] = shares[n + 3 * k + COMPONENT[qty.split(".")[1]]]
        return total
