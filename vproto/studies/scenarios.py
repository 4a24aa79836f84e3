"""Motor-driven train scenarios: direct-on-line start, shut-down, terminal short circuit.

A :class:`Scenario` says what happens (start from rest, supply cut or short
circuit from steady running), whether the compressor is loaded, and optional
overrides (a stiff coupling).  :func:`run_scenario` runs it on the MuJoCo
model with the motor, load and cylinder controllers and returns the torque
histories with their peaks against the allowables.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Optional

import numpy as np

from vproto.errors import ModelError
from vproto.model.machine import Machine
from vproto.results.sim import SimResult
from vproto.units import RPM_PER_RAD_S

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

__all__ = ["Scenario", "ScenarioResult", "run_scenario", "operating_point"]

KINDS = ("start", "shutdown", "short_circuit")
MAX_DURATION = 600.0  # [s] of one scenario run (at the default step: 6e6 steps)
MAX_SCENARIO_STEPS = 2e7  # about an hour of stepping


@dataclass(frozen=True, kw_only=True)
class Scenario:
    """One run of a motor-driven train (``[[scenario]]`` in the model file)."""

    name: str
    kind: str = "start"  # "start" (DOL from rest), "shutdown" (supply cut), "short_circuit" (terminal fault)
    loaded: bool = True
    duration: float = 6.0  # [s]
    event_time: float = 0.5  # [s] supply cut or fault, after steady running (shutdown, short circuit)
    coupling_stiffness: Optional[float] = None  # [N m/rad] override of every coupling (e.g. a stiff one)
    timestep: float = 1e-4  # [s]

    def __post_init__(self) -> None:
        el = f"[[scenario]] '{self.name}'"
        checks = [("kind", self.kind in KINDS, f"one of {list(KINDS)}", self.kind),
                  ("name", isinstance(self.name, str) and self.name.strip() != "", "a non-empty name", self.name),
                  ("duration", 0 < self.duration <= MAX_DURATION, f"a duration from 0 to {MAX_DURATION:g} s",
                   self.duration),
                  ("event_time", 0 <= self.event_time < self.duration, "a time within the run [s]",
                   self.event_time),
                  ("timestep", 1e-7 <= self.timestep <= 1e-3, "a step from 1e-7 s to 1e-3 s", self.timestep)]
        if self.coupling_stiffness is not None:
            checks.append(("coupling_stiffness", self.coupling_stiffness > 0, "a positive stiffness [N*m/rad]",
                           self.coupling_stiffness))
        for fld, ok, allowed, given in checks:
            if not ok:
                raise ModelError(file=None, element=el, field=fld, allowed=allowed, given=given)
        if self.duration / self.timestep > MAX_SCENARIO_STEPS:
            raise ModelError(file=None, element=el, field="duration",
                             allowed=f"a run of at most {MAX_SCENARIO_STEPS:.0e} steps (duration / timestep, here "
                                     f"{self.duration / self.timestep:.3g})", given=self.duration)


def _prepared(machine: Machine, sc: Scenario) -> Machine:
    from vproto.model.compressor import with_coupling_stiffness, with_load

    m = with_load(machine, sc.loaded)
    if sc.coupling_stiffness is not None:
        m = with_coupling_stiffness(m, sc.coupling_stiffness)
    return m


def operating_point(machine: Machine) -> tuple[float, float]:
    """Steady slip and speed [rad/s] where the motor's torque equals the mean load torque."""
    from scipy.optimize import brentq

    from vproto.controllers.induction_motor import steady_torque
    from vproto.lumped.excitation import cylinder_torque

    p = machine.motor.params
    ws = p.synchronous_speed

    def load(w: float) -> float:
        rpm = w * RPM_PER_RAD_S
        theta = np.linspace(0, machine.cycle_angle, 720, endpoint=False)
        t = -sum(float(np.mean(cylinder_torque(c, rpm, theta))) for c in machine.cylinders)
        for ld in machine.loads:
            t += ld.constant + ld.linear * w + ld.quadratic * w * w
        return t

    s = brentq(lambda s: float(steady_torque(p, s)) - load((1 - s) * ws), 1e-6, 0.5)
    return s, (1 - s) * ws


def _controllers(machine: Machine, sc: Scenario, slip: float | None):
    from vproto.sim.runtime import GasPressure, InductionMotor, LoadTorque, ReferenceDamping

    mot = machine.motor
    events = [(0.0, "on")]
    if sc.kind == "shutdown":
        events.append((sc.event_time, "off"))
    elif sc.kind == "short_circuit":
        events.append((sc.event_time, "short"))
    ctrl = [InductionMotor(at=mot.at, params=mot.params, kloss=mot.model == "kloss", events=tuple(events),
                           initial_slip=slip, stator=mot.stator),
            GasPressure(), ReferenceDamping()]
    ctrl += [LoadTorque(at=ld.at, constant=ld.constant, linear=ld.linear, quadratic=ld.quadratic)
             for ld in machine.loads]
    return ctrl


@dataclass(frozen=True, eq=False)
class ScenarioResult:
    scenario: Scenario
    machine_name: str
    result: SimResult
    peaks: dict  # shaft -> {"peak_nm", "at_s", "allowable_nm", "pass"}
    start_up_time_s: Optional[float]
    coast_down_time_s: Optional[float]  # supply cut or fault to 5 % of synchronous speed
    line_frequency: float
    natural_frequency_hz: float
    motor: str

    def summary(self) -> dict:
        return {"scenario": self.scenario.name, "kind": self.scenario.kind, "loaded": self.scenario.loaded,
                "coupling_stiffness": self.scenario.coupling_stiffness, "peaks": self.peaks,
                "start_up_time_s": self.start_up_time_s, "coast_down_time_s": self.coast_down_time_s,
                "first_mode_hz": self.natural_frequency_hz, "simulated_s": float(self.result.time[-1])}

    def plot(self) -> "Figure":
        """Shaft torques and motor speed against time."""
        from matplotlib.figure import Figure

        r = self.result
        fig = Figure(figsize=(11, 7.5), dpi=110, layout="constrained")
        ax, ax2 = fig.subplots(2, 1, sharex=True, height_ratios=[2, 1])
        for s in self.peaks:
            ax.plot(r.time, r[f"shaft/{s}/torque"] / 1e3, lw=0.8, label=s)
            allow = self.peaks[s]["allowable_nm"]
            if allow:
                ax.axhline(allow / 1e3, ls="--", lw=0.8, color="red")
                ax.axhline(-allow / 1e3, ls="--", lw=0.8, color="red")
        ax.set_ylabel("shaft torque [kN m]")
        ax.set_title(f"{self.machine_name}: {self.scenario.name} (dashed: allowables)")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize=8, ncols=2)
        ax2.plot(r.time, r[f"node/{self.motor}/speed"] * RPM_PER_RAD_S, color="k", lw=1.0)
        ax2.set_xlabel("time [s]")
        ax2.set_ylabel("motor speed [rev/min]")
        ax2.grid(True, alpha=0.3)
        return fig

    def spectrogram(self, shaft: str) -> "Figure":
        """Spectrogram of a shaft torque, with line frequency and the first natural frequency marked."""
        from matplotlib.figure import Figure
        from scipy.signal import spectrogram

        r = self.result
        x = r[f"shaft/{shaft}/torque"]
        fs = 1.0 / float(np.median(np.diff(r.time)))
        nper = int(min(len(x) // 8, 2 ** int(math.log2(fs * 0.25))))
        f, t, S = spectrogram(x - np.mean(x), fs=fs, nperseg=max(nper, 64), noverlap=max(nper, 64) * 3 // 4)
        fig = Figure(figsize=(11, 5), dpi=110, layout="constrained")
        ax = fig.subplots()
        top = min(f[-1], 4 * max(self.line_frequency, self.natural_frequency_hz))
        sel = f <= top
        m = ax.pcolormesh(t, f[sel], 10 * np.log10(S[sel] + 1e-30 * S.max()), shading="auto", cmap="viridis",
                          vmin=10 * np.log10(S.max()) - 60)
        ax.axhline(self.line_frequency, color="w", ls="--", lw=1, label=f"line {self.line_frequency:g} Hz")
        ax.axhline(self.natural_frequency_hz, color="orange", ls=":", lw=1.5,
                   label=f"train f1 {self.natural_frequency_hz:.1f} Hz")
        ax.set_xlabel("time [s]")
        ax.set_ylabel("frequency [Hz]")
        ax.set_title(f"{self.machine_name}: {self.scenario.name}, torque in '{shaft}' (power spectral density)")
        ax.legend(loc="upper right", fontsize=8)
        fig.colorbar(m, ax=ax, label="PSD [dB re (N m)²/Hz]")
        return fig

    def band_energy(self, shaft: str, t0: float = 0.0) -> dict:
        """Share of the torque's variance near line frequency and near the first natural frequency (±15 %)."""
        r = self.result
        sel = r.time >= t0
        x = r[f"shaft/{shaft}/torque"][sel]
        x = x - np.mean(x)
        fs = 1.0 / float(np.median(np.diff(r.time)))
        X = np.abs(np.fft.rfft(x * np.hanning(x.size))) ** 2
        f = np.fft.rfftfreq(x.size, 1 / fs)
        tot = X[f > 0.5].sum()

        def band(fc):
            return float(X[(f > 0.85 * fc) & (f < 1.15 * fc)].sum() / tot)

        return {"line_frequency": band(self.line_frequency), "natural_frequency": band(self.natural_frequency_hz)}


def run_scenario(machine: Machine, sc: Scenario) -> ScenarioResult:
    """Run one scenario of a motor-driven machine."""
    from vproto.lumped.twin import LumpedTwin
    from vproto.sim.runtime import SimConfig, simulate

    if machine.motor is None:
        raise ModelError(file=machine.source, element="machine", field="motor",
                         allowed="a [motor] table to run motor scenarios", given="none")
    m = _prepared(machine, sc)
    slip = None
    if sc.kind == "start":
        cfg = SimConfig(rpm=0.0, duration=sc.duration, start="rest", timestep=sc.timestep)
    else:
        slip, w = operating_point(m)
        # a coast-down ends near standstill: the ideal p-V tables assume forward rotation, so the rocking
        # of a stopped crank against trapped gas is not modelled
        stop = 0.03 * m.motor.params.synchronous_speed_rpm
        cfg = SimConfig(rpm=w * RPM_PER_RAD_S, duration=sc.duration, start="periodic", timestep=sc.timestep,
                        stop_below_rpm=stop)
    res = simulate(m, cfg, controllers=_controllers(m, sc, slip))
    peaks = {}
    couplings = {c.name: c for c in m.couplings}
    for s in m.shafts:
        tq = res[f"shaft/{s.name}/torque"]
        k = int(np.argmax(np.abs(tq)))
        allow = s.allowable_torque
        if s.name in couplings:
            c = couplings[s.name]
            allow = (c.allowable_fault_torque or c.allowable_torque) if sc.kind == "short_circuit" \
                else c.allowable_torque
        peaks[s.name] = {"peak_nm": float(abs(tq[k])), "at_s": float(res.time[k]),
                         "allowable_nm": allow, "pass": None if allow is None else bool(abs(tq[k]) <= allow)}
    w = res[f"node/{m.motor.at}/speed"]
    t_stop = None
    if sc.kind in ("shutdown", "short_circuit"):
        below = np.flatnonzero((res.time > sc.event_time) & (np.abs(w) * RPM_PER_RAD_S < 0.05 * m.motor.params.synchronous_speed_rpm))
        t_stop = float(res.time[below[0]] - sc.event_time) if below.size else None
    t_start = None
    if sc.kind == "start":
        final = float(np.mean(w[res.time > 0.9 * sc.duration]))
        reached = np.flatnonzero(w >= 0.98 * final)
        t_start = float(res.time[reached[0]]) if reached.size else None
    f1 = float(LumpedTwin.from_machine(m).natural_frequencies_hz[0])
    return ScenarioResult(scenario=sc, machine_name=m.name, result=res, peaks=peaks, start_up_time_s=t_start,
                          coast_down_time_s=t_stop,
                          line_frequency=m.motor.frequency, natural_frequency_hz=f1, motor=m.motor.at)
