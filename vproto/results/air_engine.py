"""Results of air-engine runs: :class:`AirEngineResult` (time-first signals) and :class:`CycleIndicators`.

Cycles are counted from TDC to TDC (crank angle passing 2πk, one working
cycle per revolution).  The indicators of a cycle come from the integrated
activations, so they carry no sampling error: ideal power
``P = ∮p dV / τ``, efficiency ``η = ∮p dV / (m_in R T_in ln(p_in/p_atm))``
with ``m_in`` the net intake mass of the cycle, mean gas temperature
``∫T dθ / 2π``, and the mass balance ``m_in − m_out`` against the change of
the cylinder's gas mass.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from vproto.errors import SimulationError, UnknownNameError, UsageError
from vproto.model.kinds.air_cylinder import GAS_STATES
from vproto.results.base import Result, json_ready
from vproto.units import RPM_PER_RAD_S

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

__all__ = ["AirEngineResult", "CycleIndicators", "GAS_STATES", "PROBES"]


#: the columns of a run's gas activations (the air cylinder's states,
#: :data:`vproto.model.kinds.air_cylinder.GAS_STATES`) and of its probes (the kernel's outputs, the air
#: engine's kinds of :mod:`vproto.sim.elements`): the data contract between the producers and this result
PROBES = ("pressure", "volume", "dvdt", "flow_in", "flow_out", "area_in", "area_out", "gas_force",
          "cam_force_in", "cam_force_ex", "push_force_in", "push_force_ex", "valve_force_in", "valve_force_ex",
          "seat_force_in", "seat_force_ex", "cam_torque", "load_torque", "friction_torque", "start_torque",
          "lift_in", "lift_ex", "cam_lift_in", "cam_lift_ex")


@dataclass(frozen=True)
class CycleIndicators:
    """One TDC-to-TDC cycle."""

    start: float  # s
    period: float  # s
    mean_speed: float  # rad/s
    min_speed: float
    max_speed: float
    work: float  # J, ∮ p dV
    ideal_power: float  # W
    mean_torque: float  # N m, indicated: ∮ p dV / 2π
    load_torque: float  # N m, mean load (output) torque
    intake_mass: float  # kg, net
    exhaust_mass: float  # kg, net
    mass_change: float  # kg, gas in the cylinder at the end minus at the start
    efficiency: float
    mean_gas_temperature: float  # K, over crank angle
    peak_pressure: float  # Pa

    @property
    def mean_speed_rpm(self) -> float:
        return self.mean_speed * RPM_PER_RAD_S

    @property
    def speed_fluctuation_rpm(self) -> float:
        """Amplitude ``(n_max − n_min)/2`` [rev/min]."""
        return 0.5 * (self.max_speed - self.min_speed) * RPM_PER_RAD_S


@dataclass(frozen=True, eq=False)
class AirEngineResult(Result):
    """Recorded run of the air engine: time-first signals (SI), per-cycle indicators, and the engine it ran.

    The signals: ``labels`` (with ``units``), read by ``result[label]`` or
    :meth:`signal`: every probe of the kernel (``pressure``, ``gas_force``,
    ``lift_in``…), every gas state (``mass``, ``temperature``, ``work``…),
    every joint's position by its name (``crank`` [rad], ``piston`` [m],
    ``intake/valve``…) and its speed as ``<joint>/speed``.
    """

    KIND: ClassVar[str] = "air_engine"
    PLOT: ClassVar[str] = "vproto.output.air_engine_plots:result_figure"

    engine: Any  # the vproto.model.air_engine.AirEngine that ran
    t: np.ndarray
    qpos: np.ndarray  # (n, nq)
    qvel: np.ndarray
    act: np.ndarray  # (n, 6) gas states, named by gas_states
    probes: np.ndarray  # (n, n_probes) kernel probes, named by probe_names
    joints: dict
    wall_time: float
    steps: int
    meta: dict = field(default_factory=dict)
    probe_names: tuple[str, ...] = ()  # names of the probes' columns (default: the kernel's PROBES)
    gas_states: tuple[str, ...] = ()  # names of the activations' columns (default: the build's GAS_STATES)

    def __post_init__(self) -> None:
        if not self.probe_names or not self.gas_states:  # made by hand: the producers' layouts
            object.__setattr__(self, "probe_names", tuple(self.probe_names or PROBES))
            object.__setattr__(self, "gas_states", tuple(self.gas_states or GAS_STATES))
        n = self.t.size
        for what, a, cols in (("qpos", self.qpos, None), ("qvel", self.qvel, None),
                              ("act", self.act, len(self.gas_states)), ("probes", self.probes, len(self.probe_names))):
            if a.shape[0] != n or (cols is not None and a.shape[1] != cols):
                raise UsageError(f"AirEngineResult: {what} {a.shape} does not match time ({n})"
                                 + ("" if cols is None else f" and its {cols} names"))
        self._stamp()

    # --- signals (time first) ------------------------------------------------------------------
    @property
    def time(self) -> np.ndarray:
        """Sample times [s] (the same array as ``t``)."""
        return self.t

    @property
    def labels(self) -> tuple[str, ...]:
        """Every signal name: probes, gas states, joint positions, ``<joint>/speed``."""
        return (tuple(self.probe_names) + tuple(self.gas_states) + tuple(self.joints)
                + tuple(f"{j}/speed" for j in self.joints))

    @property
    def units(self) -> tuple[str, ...]:
        return tuple(self.unit(n) for n in self.labels)

    @property
    def data(self) -> np.ndarray:
        """(n, len(labels)) array of every signal, time first."""
        return np.column_stack([self.signal(n) for n in self.labels])

    def unit(self, name: str) -> str:
        """SI unit of a signal (``""`` when dimensionless or not known)."""
        if name.endswith("/speed") and name[:-6] in self.joints:
            u = _joint_unit(name[:-6])
            return f"{u}/s"
        if name in self.joints:
            return _joint_unit(name)
        if name in self.probe_names or name in self.gas_states:
            return _UNITS.get(name, "")
        raise UnknownNameError(f"no signal {name!r}; one of {list(self.labels)}")

    def __getitem__(self, name: str) -> np.ndarray:
        return self.signal(name)

    def __contains__(self, name: str) -> bool:
        return name in self.labels

    def select(self, pattern: str) -> list[str]:
        """Labels matching a glob pattern, e.g. ``"*_force_in"``."""
        from fnmatch import fnmatchcase

        return [x for x in self.labels if fnmatchcase(x, pattern)]

    def signal(self, name: str) -> np.ndarray:
        if name in self.probe_names:
            return self.probes[:, self.probe_names.index(name)]
        if name in self.gas_states:
            return self.act[:, self.gas_states.index(name)]
        if name in self.joints:
            return self.qpos[:, self.joints[name][0]]
        if name.endswith("/speed") and name[:-6] in self.joints:
            return self.qvel[:, self.joints[name[:-6]][1]]
        raise UnknownNameError(f"no signal {name!r}; one of {list(self.labels)}")

    @property
    def theta(self) -> np.ndarray:
        return self.signal("crank")

    @property
    def speed(self) -> np.ndarray:
        return self.qvel[:, self.joints["crank"][1]]

    @property
    def speed_rpm(self) -> np.ndarray:
        return self.speed * RPM_PER_RAD_S

    @property
    def valve_lift(self) -> dict[str, np.ndarray]:
        return {"intake": self.signal("lift_in"), "exhaust": self.signal("lift_ex")}

    # --- cycles ------------------------------------------------------------------------------
    def cycle_bounds(self) -> list[tuple[int, int]]:
        """Sample index pairs (i0, i1) of complete TDC-to-TDC cycles (forward rotation)."""
        k = np.floor(self.theta / (2 * math.pi))
        up = np.nonzero(np.diff(k) > 0)[0] + 1  # first sample past each TDC
        return [(int(a), int(b)) for a, b in zip(up[:-1], up[1:])]

    def _at(self, y: np.ndarray, i: int, target: float) -> float:
        """``y`` interpolated linearly at the crank angle ``target`` between samples i−1 and i."""
        th = self.theta
        f = (target - th[i - 1]) / (th[i] - th[i - 1])
        return float(y[i - 1] + f * (y[i] - y[i - 1]))

    def cycles(self) -> list[CycleIndicators]:
        e = self.engine
        R = e.gas.R
        out = []
        w = self.speed
        p = self.signal("pressure")
        load = -self.signal("load_torque")
        for i0, i1 in self.cycle_bounds():
            th0 = 2 * math.pi * math.floor(self.theta[i0] / (2 * math.pi))
            th1 = th0 + 2 * math.pi
            at = lambda y, i, th: self._at(y, i, th)  # noqa: E731
            t0, t1 = at(self.t, i0, th0), at(self.t, i1, th1)
            d = {name: at(self.act[:, j], i1, th1) - at(self.act[:, j], i0, th0)
                 for j, name in enumerate(self.gas_states)}
            mass = self.signal("mass")
            m0 = at(mass, i0, th0)
            m1 = at(mass, i1, th1)
            tau = t1 - t0
            work = d["work"]
            exergy = d["intake_mass"] * R * e.supply.temperature * math.log(e.supply.pressure / e.atmosphere)
            sl = slice(i0, i1)
            out.append(CycleIndicators(
                start=t0, period=tau, mean_speed=2 * math.pi / tau, min_speed=float(w[sl].min()),
                max_speed=float(w[sl].max()), work=work, ideal_power=work / tau, mean_torque=work / (2 * math.pi),
                load_torque=float(np.trapezoid(load[sl], self.t[sl]) / (self.t[i1 - 1] - self.t[i0]))
                if i1 - i0 > 2 else float("nan"),
                intake_mass=d["intake_mass"], exhaust_mass=d["exhaust_mass"], mass_change=m1 - m0,
                efficiency=work / exergy if exergy > 0 else float("nan"),
                mean_gas_temperature=d["temperature_angle"] / (2 * math.pi), peak_pressure=float(p[sl].max())))
        return out

    def steady(self, n: int = 3) -> CycleIndicators:
        """Mean of the last ``n`` complete cycles (indicators averaged, extremes over all of them)."""
        cyc = self.cycles()
        if not cyc:
            raise SimulationError(f"{self.engine.name}: the run completed no cycle (t = {self.t[-1]:.3g} s, crank at "
                                  f"{math.degrees(self.theta[-1]):.0f} deg); remedy: a longer duration or a larger "
                                  "starting torque")
        last = cyc[-n:]
        mean = {f: float(np.mean([getattr(c, f) for c in last])) for f in CycleIndicators.__dataclass_fields__}
        mean["min_speed"] = min(c.min_speed for c in last)
        mean["max_speed"] = max(c.max_speed for c in last)
        mean["start"] = last[0].start
        mean["period"] = float(np.sum([c.period for c in last]) / len(last))
        mean["mean_speed"] = 2 * math.pi / mean["period"]
        mean["peak_pressure"] = max(c.peak_pressure for c in last)
        return CycleIndicators(**mean)

    def startup_time(self, fraction: float = 0.9) -> float:
        """First time [s] the revolution-averaged speed reaches ``fraction`` of the steady mean speed."""
        cyc = self.cycles()
        if len(cyc) < 2:
            return float("nan")
        target = fraction * self.steady().mean_speed
        for c in cyc:
            if c.mean_speed >= target:
                return c.start + c.period
        return float("nan")

    def last_cycle(self) -> slice:
        i0, i1 = self.cycle_bounds()[-1]
        return slice(i0 - 1, i1 + 1)

    def summary(self) -> dict:
        s = self.steady()
        return {
            "mean_torque_nm": s.mean_torque, "load_torque_nm": s.load_torque, "mean_speed_rpm": s.mean_speed_rpm,
            "ideal_power_w": s.ideal_power, "efficiency": s.efficiency, "mean_gas_temperature_k": s.mean_gas_temperature,
            "peak_pressure_mpa": s.peak_pressure / 1e6, "speed_fluctuation_rpm": s.speed_fluctuation_rpm,
            "intake_mass_per_cycle_g": s.intake_mass * 1e3, "startup_time_s": self.startup_time(),
            "cycles": len(self.cycles()), "wall_s_per_cycle": self.wall_time / max(1, len(self.cycles())),
        }

    def to_dict(self) -> dict:
        """The steady indicators of the run (:meth:`summary`) with its settings."""
        return json_ready({"model": getattr(self.engine, "name", ""), **self.summary(), "steps": int(self.steps),
                           "simulated_s": float(self.t[-1]),
                           "simulation": {k: v for k, v in self.meta.items()
                                          if k in ("timestep", "integrator", "record_every")}})

    # --- output -----------------------------------------------------------------------------
    def plot(self, kind: str = "overview") -> "Figure":
        """Figures: ``overview`` (speed, pressure, torque, valve lift), ``pv``, ``ptheta``
        (:func:`vproto.output.air_engine_plots.result_figure`)."""
        return Result.plot(self, kind)


def _joint_unit(name: str) -> str:
    """Hinges (crank, camshaft, rockers) turn [rad]; slides (piston, followers, valves) move [m]."""
    return "rad" if name in ("crank", "camshaft") or name.endswith("rocker") else "m"


_UNITS = {
    "pressure": "Pa", "volume": "m^3", "dvdt": "m^3/s", "flow_in": "kg/s", "flow_out": "kg/s", "area_in": "m^2",
    "area_out": "m^2", "gas_force": "N", "cam_force_in": "N", "cam_force_ex": "N", "push_force_in": "N",
    "push_force_ex": "N", "valve_force_in": "N", "valve_force_ex": "N", "seat_force_in": "N", "seat_force_ex": "N",
    "cam_torque": "N*m", "load_torque": "N*m", "friction_torque": "N*m", "start_torque": "N*m", "lift_in": "m",
    "lift_ex": "m", "cam_lift_in": "m", "cam_lift_ex": "m",
    "mass": "kg", "temperature": "K", "intake_mass": "kg", "exhaust_mass": "kg", "work": "J",
    "temperature_angle": "K*rad",
}
