"""PETSc's generalized-α for second-order systems (TSALPHA2) as an alternative integrator.

    F(t, U, U_t, U_tt) = M U_tt + F_int(U) - Σ_k φ_k(t) F_k = 0

through petsc4py's I2Function/I2Jacobian (J = ∂F/∂U + a ∂F/∂U_tt = K_t + a M, the
shift a from TS), with held coordinates as rows s (U - Ū).  TSALPHA2 is the
Chung-Hulbert form: the whole residual is evaluated at the α-weighted intermediate
state (refs/generalized_alpha.md §3), with its own start-up for the initial acceleration,
so joints with multipliers (index-3 constraints enforced at t_{n+1} in Arnold & Brüls)
are not offered here: scenes with joints use `generalized-alpha`.  The radius is the
scene's rho_inf (-ts_alpha_radius overrides); every -ts_/-snes_/-ksp_/-pc_ option applies.
Plastic history is committed at U_{n+1} after each converged step (post-step hook).
"""
import numpy as np
from petsc4py import PETSc

from .dynamic import DynamicFailure, DynamicProblem, Step
from .options import insert_defaults


class Alpha2(DynamicProblem):
    def __init__(self, assembler, settings):
        if assembler.model.joints.count or assembler.model.rigid_bodies:
            raise DynamicFailure("integrator 'alpha2' does not take joints (Lagrange multipliers): "
                                 "use integrator = 'generalized-alpha'")
        super().__init__(assembler, settings)
        self.lam = np.zeros(0)
        from ..constraints.distributed import DistributedJoints
        from ..constraints.joints import JointEquations
        self.joints = DistributedJoints(JointEquations(), assembler.owned, assembler.comm)
        insert_defaults({"ts_alpha_radius": settings["rho_inf"], "snes_rtol": settings["tolerance"],
                         "snes_max_it": settings["max_iterations"]})
        ts = self.ts = PETSc.TS().create(comm=assembler.comm)
        ts.setType(PETSc.TS.Type.ALPHA2)
        ts.setI2Function(self._function, assembler.x.duplicate())
        ts.setI2Jacobian(self._jacobian, assembler.J, assembler.J)
        ts.setTimeStep(settings["dt"])
        ts.setMaxTime(settings["t_end"])
        ts.setMaxSteps(10 ** 9)
        ts.setExactFinalTime(PETSc.TS.ExactFinalTime.MATCHSTEP)
        ts.setFromOptions()

    def _function(self, ts, t, U, V, A, F):
        self.external_force(t, self.asm.force_ref)
        self.asm.residual(U, F, 1.0)
        self.M.multAdd(A, F, F)

    def _jacobian(self, ts, t, U, V, A, shift_v, shift_a, J, P):
        values = self.asm.tangent_values(U, 1.0) + shift_a * self.mass_values
        J.setValuesCOO(values, PETSc.InsertMode.INSERT_VALUES)
        J.assemble()
        if P != J:
            P.setValuesCOO(values, PETSc.InsertMode.INSERT_VALUES)
            P.assemble()

    def joint_reaction(self, out):
        out.zeroEntries()
        return out

    def run(self, on_step):
        U, V = self.asm.X0.copy(), self.asm.x.duplicate()
        V.zeroEntries()
        self.ts.setSolution2(U, V)
        state = {"steps": 0, "iterations": 0, "interrupted": False}

        def post_step(ts):
            U1, V1 = ts.getSolution2()
            self.asm.commit(U1)
            U1.copy(self.q)
            V1.copy(self.v)
            its = ts.getSNES().getIterationNumber()
            state["steps"] += 1
            state["iterations"] += its
            try:
                on_step(Step(state["steps"], ts.getTime(), its), self)
            except KeyboardInterrupt:
                # an exception cannot cross TSSolve cleanly: stop TS at this step, re-raise after
                state["interrupted"] = True
                ts.setConvergedReason(PETSc.TS.ConvergedReason.CONVERGED_USER)

        self.ts.setPostStep(post_step)
        self.ts.solve(U)
        if state["interrupted"]:
            raise KeyboardInterrupt
        reason = self.ts.getConvergedReason()
        if reason < 0:
            raise DynamicFailure(f"TS alpha2 stopped at t = {self.ts.getTime():.6g}: "
                                 f"{_reason_name(reason)} (try a smaller dt, or -ts_adapt_type basic)")
        return state["steps"], state["iterations"]


def _reason_name(code):
    for name in dir(PETSc.TS.ConvergedReason):
        if not name.startswith("_") and getattr(PETSc.TS.ConvergedReason, name) == code:
            return name
    return str(code)
