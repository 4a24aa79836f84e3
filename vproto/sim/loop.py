"""The one step loop of every time-domain run, and its one health check.

:func:`step_loop` advances a MuJoCo model with a compiled kernel installed, in chunks of ``every``
steps (one ``mj_step(model, data, nstep)`` call per chunk, so the stepping stays in C), and after
each chunk samples the state; every ``check_every`` samples it runs the health check, draws the
progress bar (:class:`vproto.progress.Progress`) and asks whether to stop early.  Events (a motor
switching, the air engine's starting torque going off) are applied at the step they are due,
splitting a chunk if they fall inside one.  The kernel is installed before the first step and
uninstalled on every way out — the end, an early stop, a :class:`~vproto.errors.SimulationError`
from the health check, a user callback's error, a ``KeyboardInterrupt`` or a cancellation — so the
next run in the process finds MuJoCo's callbacks free.

:class:`Health` is the one health check (:meth:`Health.check`), in this order: a non-finite
state (NaN/inf: divergence), the machine's own state checks (the air engine's gas state, a crank
turning backwards), a speed beyond a limit (runaway or divergence), the slider-crank loop residual,
the gear residual, exponential growth of the shafts' elastic energy (:class:`EnergyGrowth`) and
MuJoCo's warnings.  Each part is optional; each failure raises a
:class:`~vproto.errors.SimulationError` saying when, what broke, the cause and the remedy, in the
words of the run's front end (``wording``: ``"train"`` for :func:`vproto.sim.runtime.simulate`,
whose remedies name the CLI's ``--dt``; ``"air_engine"`` for :func:`vproto.sim.air_engine.simulate`,
whose remedies name the model file's ``[air_engine_runs]`` timestep).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

from vproto.errors import SimulationError
from vproto.units import RPM_PER_RAD_S

__all__ = ["step_loop", "Health", "EnergyGrowth", "GEAR_RESIDUAL_LIMIT", "loop_residual_of_train",
           "gear_residual_of_train"]

GEAR_RESIDUAL_LIMIT = 0.05  # [rad] a gear equality this far off has come apart (runs show < 1e-6 rad)


# ---------------------------------------------------------------- health

class EnergyGrowth:
    """Detects exponential growth of the elastic energy ``Σ k θ²/2`` of the shafts (a numerical
    instability): checked with the health check; after two cycles, energy above 1e4 × the largest
    value seen in the first two stops the run."""

    def __init__(self, machine, A: np.ndarray, samples_per_cycle: int, enabled: bool = True) -> None:
        self.enabled = enabled and samples_per_cycle > 0
        idx = {n: i for i, n in enumerate(machine.node_names)}
        self.S = np.array([A[idx[s.between[0]]] - A[idx[s.between[1]]] for s in machine.shafts]).reshape(-1, A.shape[1])
        self.k = np.array([s.stiffness for s in machine.shafts])
        self.nv = A.shape[1]
        self.first = 2 * samples_per_cycle
        self.base = 0.0
        self.peak = 0.0
        self.name = machine.name

    def check(self, qpos: np.ndarray, k: int, t: float, h: float) -> None:
        if not self.enabled or not self.k.size:
            return
        tw = self.S @ qpos[:self.nv]
        e = 0.5 * float(self.k @ (tw * tw))
        if k <= self.first:
            self.base = max(self.base, e)
            return
        self.peak = max(self.peak, e)
        if self.base > 0 and self.peak > 1e4 * self.base:
            raise SimulationError(
                f"'{self.name}': the shafts' elastic energy grew {self.peak / self.base:.3g}x above its first-cycle "
                f"value by t = {t:.4g} s: a numerical instability (step {h:.3g} s against the stiffest mode) "
                f"or an unstable controller; halve --dt or check the governor and damper settings")


def loop_residual_of_train(machine, model, A: np.ndarray, cyl_cols) -> Callable:
    """``f(data)``: the largest slider-crank loop violation [m] of a crank train's cylinders
    (``cyl_cols``: (piston qpos address, cylinder)), from the node angles and the exact kinematics."""
    from vproto.model import slider_crank

    idx = {n: i for i, n in enumerate(machine.node_names)}
    nv = model.nv

    def residual(data) -> float:
        theta = A @ data.qpos[:nv]
        worst = 0.0
        for j, c in cyl_cols:
            x = slider_crank.piston_position(theta[idx[c.at]] - c.tdc_angle, c.throw, c.rod_length, c.eccentricity)
            worst = max(worst, abs(float(data.qpos[j] - x)))
        return worst

    return residual


def gear_residual_of_train(machine, model, A: np.ndarray) -> Callable | None:
    """``f(data)``: the largest violation [rad] of a gear's ``θb = ratio·θa`` (absolute angles from 0);
    None without gears."""
    if not machine.gears:
        return None
    idx = {n: i for i, n in enumerate(machine.node_names)}
    pairs = [(idx[g.between[0]], idx[g.between[1]], g.ratio) for g in machine.gears]
    nv = model.nv

    def residual(data) -> float:
        theta = A @ data.qpos[:nv]
        return max(abs(float(theta[b] - r * theta[a])) for a, b, r in pairs)

    return residual


def _equality_rows(model, data, names: Sequence[str]) -> np.ndarray:
    """Rows of ``data.efc_pos`` of the named equality constraints (equalities are always active)."""
    import mujoco

    ids = [model.equality(n).id for n in names]
    n = data.nefc
    return np.flatnonzero((data.efc_type[:n] == int(mujoco.mjtConstraint.mjCNSTR_EQUALITY))
                          & np.isin(data.efc_id[:n], ids))


def equality_residual(model, names: Sequence[str]) -> Callable:
    """``f(data)``: the largest ``|efc_pos|`` of the named equality constraints (a connect's three
    rows, a joint equality's one) at the last evaluation of the dynamics."""

    def residual(data) -> float:
        rows = _equality_rows(model, data, names)
        return float(np.max(np.abs(data.efc_pos[rows]))) if rows.size else 0.0

    return residual


@dataclass(eq=False)
class Health:
    """What the health check of a run looks at; every part is optional.

    ``name``: the machine as the messages name it; ``timestep`` [s]; ``wording``: ``"train"`` or
    ``"air_engine"`` (see the module docstring); ``finite_act``: the activations must be finite too;
    ``stiffest_rate``: the fastest rate [1/s] a non-finite state is blamed on (air engine);
    ``speed_rows``: the speeds checked are ``speed_rows @ qvel`` [rad/s], against ``speed_limit``;
    ``loop_residual``/``gear_residual``: ``f(data)`` [m]/[rad] against ``loop_limit``/``gear_limit``,
    every ``constraint_every``-th check; ``growth``: an :class:`EnergyGrowth`; ``state_checks``:
    the machine's own ``f(data, where)`` raising a :class:`SimulationError`; ``mujoco_warnings``:
    stop on any MuJoCo warning.
    """

    name: str
    timestep: float
    wording: str = "train"
    finite_act: bool = False
    stiffest_rate: float = math.nan
    speed_rows: np.ndarray | None = None
    speed_limit: float = math.inf
    loop_residual: Callable | None = None
    loop_limit: float = 5e-4
    gear_residual: Callable | None = None
    gear_limit: float = GEAR_RESIDUAL_LIMIT
    constraint_every: int = 1
    growth: EnergyGrowth | None = None
    state_checks: Sequence[Callable] = field(default_factory=tuple)
    mujoco_warnings: bool = False

    def check(self, data, k: int, t: float | None = None) -> None:
        """The health check after sample ``k`` (at time ``t``, default ``data.time``)."""
        t = float(data.time) if t is None else t
        h = self.timestep
        air = self.wording == "air_engine"
        where = f"{self.name}: t = {t:.4g} s"
        finite = np.all(np.isfinite(data.qpos)) and np.all(np.isfinite(data.qvel))
        if finite and self.finite_act:
            finite = np.all(np.isfinite(data.act))
        if not finite:
            if air:
                raise SimulationError(
                    f"{where}: the state became NaN/inf; cause: an unstable step — the time step {h:g} s against "
                    f"the stiffest rate {self.stiffest_rate:.4g} 1/s; remedy: a smaller [air_engine_runs] timestep")
            raise SimulationError(
                f"'{self.name}' diverged at t = {t:.4g} s (NaN in the state): the step {h:.3g} s is too large for "
                f"the stiffest dynamics or a force is unbounded; halve --dt, or check the excitation amplitudes")
        for f in self.state_checks:
            f(data, where)
        if self.speed_rows is not None:
            w = self.speed_rows @ data.qvel
            i = int(np.argmax(np.abs(w)))
            if abs(w[i]) > self.speed_limit:
                if air:
                    raise SimulationError(
                        f"{where}: runaway crank speed {w[i] * RPM_PER_RAD_S:.0f} rev/min (limit "
                        f"{self.speed_limit * RPM_PER_RAD_S:.0f}); cause: the load cannot hold the engine; remedy: a "
                        "larger [load] linear or constant, or a lower supply pressure")
                raise SimulationError(
                    f"'{self.name}' diverged at t = {t:.4g} s: a node turns at {abs(w[i]) * RPM_PER_RAD_S:.3g} "
                    f"rev/min, 20x the driver speed; the governor cannot hold the mean torque (stiffen [governor]) "
                    f"or the step {h:.3g} s is unstable (halve --dt)")
        if k % self.constraint_every == 0:
            if self.loop_residual is not None:
                worst = self.loop_residual(data)
                if worst > self.loop_limit:
                    if air:
                        raise SimulationError(f"{where}: slider-crank loop open by {worst * 1e3:.3g} mm; remedy: a "
                                              "smaller timestep")
                    raise SimulationError(
                        f"'{self.name}': the slider-crank loop opened by {worst * 1e3:.3g} mm at t = {t:.4g} s "
                        f"(limit {self.loop_limit * 1e3:.3g} mm): the connect constraint cannot follow at step "
                        f"{h:.3g} s; halve --dt (the constraint time constant is 5·dt with RK4)")
            if self.gear_residual is not None:
                worst = self.gear_residual(data)
                if worst > self.gear_limit:
                    if air:
                        raise SimulationError(f"{where}: timing gears slipped by {worst * 1e3:.3g} mrad (limit "
                                              f"{self.gear_limit * 1e3:.3g} mrad); remedy: a smaller timestep")
                    raise SimulationError(
                        f"'{self.name}': a gear slipped by {worst * 1e3:.3g} mrad at t = {t:.4g} s (limit "
                        f"{self.gear_limit * 1e3:.3g} mrad): the gear constraint cannot follow at step {h:.3g} s; "
                        "halve --dt")
        if self.growth is not None:
            self.growth.check(data.qpos, k, t, h)
        if self.mujoco_warnings and np.any(data.warning.number):
            import mujoco

            names = [mujoco.mjtWarning(i).name for i, n in enumerate(data.warning.number) if n]
            raise SimulationError(f"'{self.name}': MuJoCo warned {names} at t = {t:.4g} s; "
                                  f"the model or step is ill-conditioned: halve --dt")


# ---------------------------------------------------------------- the loop

def step_loop(model, data, *, samples: int, every: int, record: Callable[[int], None],
              install: Callable[[], None], uninstall: Callable[[], None],
              events: Sequence[tuple[int, Callable[[], None]]] = (), health: Health | None = None,
              check_every: int = 32, after_chunk: Callable[[], None] | None = None,
              on_sample: Callable[[int], None] | None = None, stop: Callable[[int], bool] | None = None,
              bar=None, status: Callable[[int], tuple[float, str]] | None = None,
              cancel=None, check_first: bool = False, until: Callable[[int], bool] | None = None) -> int:
    """Step ``samples`` chunks of ``every`` steps from the state in ``data``; returns the number of
    samples recorded (``samples + 1`` unless stopped early), counting the initial state, sample 0.

    ``record(k)`` samples the state after chunk ``k`` (``record(0)`` the initial one, before the first
    step); ``install()``/``uninstall()`` put the kernel in place and take it away (``uninstall`` runs on
    every way out); ``events``: ``(step index, action)``, each action run once the run has made that
    many steps (before the next step and before the sample at that step; a chunk is split at an event
    inside it); ``after_chunk()`` after each chunk, before the sample (a Python callback's error
    check); ``on_sample(k)`` after each sample (a controller's update).  Every ``check_every``
    samples and at the last: ``health.check``, the progress ``bar`` (``bar.update(*status(k))``,
    default ``(k, "")``), ``cancel`` (an object with ``is_set()``, e.g. a ``threading.Event``: stops the
    run with a :class:`SimulationError`) and ``stop(k)`` (True: end the run after this sample);
    ``until(k)`` is asked after every sample (True: end the run there: a steady state reached);
    ``check_first``: check the initial state too.
    """
    import mujoco

    pending = sorted(events, key=lambda ev: ev[0])
    pos = 0  # steps made

    def due() -> None:
        while pending and pending[0][0] <= pos:
            pending.pop(0)[1]()

    record(0)
    n = samples + 1
    said: list[str] = []  # MuJoCo's warnings of this run: kept for the error, not written to MUJOCO_LOG.TXT
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(lambda msg: said.append(str(msg)) if len(said) < 8 else None)
    install()
    try:
        if health is not None and check_first:
            health.check(data, 0)
        for k in range(1, samples + 1):
            due()
            todo = every
            while pending and pending[0][0] < pos + todo:
                part = pending[0][0] - pos
                mujoco.mj_step(model, data, part)
                pos += part
                todo -= part
                due()
            if todo > 0:
                mujoco.mj_step(model, data, todo)
                pos += todo
            due()
            if after_chunk is not None:
                after_chunk()
            record(k)
            if on_sample is not None:
                on_sample(k)
            if until is not None and until(k):
                if health is not None:
                    health.check(data, k)
                n = k + 1
                break
            if k % check_every == 0 or k == samples:
                if health is not None:
                    health.check(data, k)
                if bar is not None:
                    bar.update(*(status(k) if status is not None else (k, "")))
                if cancel is not None and cancel.is_set():
                    raise SimulationError(f"{health.name if health else 'run'}: cancelled at t = {data.time:.4g} s")
                if stop is not None and stop(k):
                    n = k + 1
                    break
    except SimulationError as exc:
        if said:
            raise SimulationError(f"{exc} (MuJoCo: {said[0].strip()})") from exc
        raise
    finally:
        mujoco.set_mju_user_warning(previous)
        uninstall()
        if bar is not None:
            bar.close()
    return n
