"""The periodic steady state of a constant-speed run, by shooting.

A steady-state run starts from the lumped twin's linear periodic solution of the same excitation
(:func:`vproto.sim.runtime.initial_state`); what the twin leaves out (the slider-crank's varying
inertia, its second-order forces, any nonlinear element) then settles as a transient that, on the
slow governor mode, takes a hundred cycles or more.  :func:`periodic_start` removes it: Newton's
method on the one-cycle map ``x ↦ Φ(x)`` of the MuJoCo model (``x`` the node angles relative to the
rigid rotation and the node speeds at the driver's angle 0, ``Φ`` one working cycle later), its
Jacobian ``Φ' − I`` first from the monodromy matrix ``exp(A T)`` of the twin with the governor's
spring and damper, then corrected after every step by Broyden's rank-one update (the model's
slider-crank and nonlinear terms are not the twin's), so each iteration costs one simulated cycle.
The fixed point is the periodic orbit; a run started on it is steady from its first cycle.

Shooting needs a restoring mean-speed control with a state of the train (a ``[governor]``): the
cycle-mean hold's torque is a state of its own, updated once per cycle, and a free train has no
isolated periodic orbit.  Trains with ``[[bearing]]`` translations are not shot yet.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from vproto.errors import ModelError, SimulationError

__all__ = ["ShootingResult", "periodic_start", "monodromy"]


@dataclass(frozen=True)
class ShootingResult:
    """The periodic start: node ``angles`` [rad] and ``speeds`` [rad/s] (the twin's coordinates) at the
    driver's angle 0, the Newton ``iterations`` (each one simulated cycle), the scaled residual of each
    (``residuals``: the largest change over one cycle of an angle or a speed, over the periodic
    motion's own range of it), and whether it ``converged`` below ``tolerance``."""

    angles: np.ndarray
    speeds: np.ndarray
    iterations: int
    residuals: tuple[float, ...]
    converged: bool
    tolerance: float
    state: dict | None = None  # the whole MuJoCo state at the start ({"qpos", "qvel"}): simulate(initial=...)

    @property
    def cycles_simulated(self) -> int:
        """Simulated cycles the shooting took: one per iteration."""
        return self.iterations

    def describe(self) -> str:
        last = self.residuals[-1] if self.residuals else float("nan")
        state = "converged" if self.converged else "did not converge"
        return (f"periodic start by shooting: {state} in {self.iterations} Newton iteration"
                f"{'s' if self.iterations != 1 else ''} ({self.cycles_simulated} simulated cycles), residual "
                f"{last:.1e} of the motion per cycle (tolerance {self.tolerance:.0e})")


def monodromy(machine, rpm: float, governor) -> tuple[np.ndarray, np.ndarray]:
    """``(exp(A T), T)`` of the twin's reduced coordinates with the governor's spring and damper to the
    reference, over one working cycle at ``rpm``; and the reduction ``T`` (twin coordinates = T y)."""
    import scipy.linalg

    from vproto.lumped.twin import LumpedTwin
    from vproto.units import rpm_to_rad_s

    twin = LumpedTwin.cached(machine)
    T = twin.transform
    tg = T[twin.node_names.index(governor.at)]  # the governor node's row: its spring and damper on the reduced
    Kr = twin.Kr + governor.stiffness * np.outer(tg, tg)
    Cr = twin.Cr + governor.damping * np.outer(tg, tg)
    n = Kr.shape[0]
    Ji = np.linalg.inv(twin.Jr)
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-Ji @ Kr, -Ji @ Cr]])
    period = machine.cycle_angle / rpm_to_rad_s(rpm)
    return scipy.linalg.expm(A * period), T


def periodic_start(machine, config, *, controllers=None, callbacks=(), tolerance: float = 1e-6,
                   max_iterations: int = 12) -> ShootingResult:
    """The periodic orbit of the constant-speed run ``config`` (its ``rpm``; ``cycles`` and ``duration``
    are not used), by Newton iterations of one simulated cycle each from the twin's periodic start."""
    from vproto.lumped.twin import LumpedTwin
    from vproto.model.rigid_motion import rigid_motion
    from vproto.mujoco.build import build_spec
    from vproto.sim.runtime import SpeedGovernor, default_controllers, initial_state, simulate
    from vproto.units import rpm_to_rad_s

    if config.rpm_end is not None or config.start != "periodic" or config.rpm <= 0:
        raise ModelError(file=machine.source, element="simulation", field="steady",
                         allowed="a constant-speed run from the periodic start (no ramp, no start from rest)",
                         given=f"rpm_end = {config.rpm_end:g}" if config.rpm_end is not None else
                         f"start = {config.start!r}" if config.rpm > 0 else f"rpm = {config.rpm:g}")
    controllers = list(controllers) if controllers is not None else default_controllers(machine, config)
    gov = next((c.governor for c in controllers if isinstance(c, SpeedGovernor)), None)
    if gov is None or gov.stiffness <= 0:
        raise ModelError(file=machine.source, element="simulation", field="steady",
                         allowed="a run with a [governor] spring (shooting needs the mean speed held by a state of "
                                 "the train; the cycle-mean hold keeps its own): add a [governor] or analyse a long "
                                 "run", given="no governor")
    twin = LumpedTwin.cached(machine)
    if len(twin.node_names) != len(machine.node_names):
        raise ModelError(file=machine.source, element="simulation", field="steady",
                         allowed="a train without [[bearing]] translations (not shot yet)", given="bearings")
    u = rigid_motion(machine)
    one = replace(config, cycles=1, duration=None, progress=False)
    M, T = monodromy(machine, config.rpm, gov)
    P = np.linalg.pinv(T)  # twin coordinates -> reduced
    jac = M - np.eye(M.shape[0])
    names = machine.node_names
    build = build_spec(machine, timestep=config.timestep, integrator=config.integrator, driver=True,
                       formulation=config.formulation, visuals=False)
    model = build.compile()

    def cycle(start):
        res = simulate(machine, one, controllers=controllers, callbacks=callbacks, initial=start,
                       probes=[f"node/{n}/*" for n in names])
        ref = res["driver/driver/angle"]
        a = np.stack([res[f"node/{n}/angle"] for n in names], axis=1)
        v = np.stack([res[f"node/{n}/speed"] for n in names], axis=1)
        return res, a, a - np.outer(ref, u), v

    angles, speeds = initial_state(machine, config.rpm, gov, "periodic")
    start: object = (angles, speeds)
    residuals: list[float] = []
    previous = None
    converged = False
    k = 0
    for k in range(1, max_iterations + 1):
        res, a_abs, a, v = cycle(start)
        x0a, x0v = a[0], v[0]
        ra, rv = a[-1] - x0a, v[-1] - x0v
        scale_a = max(float(np.ptp(a, axis=0).max()), 1e-12)
        scale_v = max(float(np.ptp(v, axis=0).max()), 1e-9 * rpm_to_rad_s(config.rpm))
        residuals.append(max(float(np.abs(ra).max()) / scale_a, float(np.abs(rv).max()) / scale_v))
        if not all(map(math.isfinite, (residuals[-1], scale_a, scale_v))):
            raise SimulationError(f"{machine.name}: shooting for the periodic state diverged at iteration {k}; "
                                  "analyse a long run instead")
        if residuals[-1] <= tolerance:
            converged = True
            break
        r = np.concatenate([P @ ra, P @ rv])
        if previous is not None:  # Broyden's update: the twin's Jacobian corrected by the model's own steps
            dr, dx = r - previous[0], previous[1]
            jac = jac + np.outer(dr - jac @ dx, dx) / float(dx @ dx)
        dy = np.linalg.solve(jac, -r)
        previous = (r, dy)
        m = dy.size // 2
        new_a, new_v = x0a + T @ dy[:m], x0v + T @ dy[m:]
        # the next start: the end state of this cycle, its node coordinates moved to the Newton point; the
        # states the nodes do not fix (the slider-crank's constraint slack) carry over from the end
        q_end, v_end = res.qpos[-1], np.asarray(res.meta["final_qvel"])
        qpos = q_end - build.qpos(model, a_abs[-1]) + build.qpos(model, new_a)
        qvel = v_end - build.qvel(model, a_abs[-1], v[-1]) + build.qvel(model, new_a, new_v)
        start = {"qpos": qpos, "qvel": qvel}
        angles, speeds = new_a, new_v
    return ShootingResult(angles=angles, speeds=speeds, iterations=k, residuals=tuple(residuals), converged=converged,
                          tolerance=tolerance, state=start if isinstance(start, dict) else None)
