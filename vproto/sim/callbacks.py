"""User torque callbacks of the time domain: a user's own engine map, governor or load in Python.

Two forms, both called at every evaluation of the dynamics (four times per RK4 step), after the
built-in controllers:

- **plain Python** ``f(t, angle, speed) -> {node: torque}``: ``t`` the time [s], ``angle`` and
  ``speed`` read-only mappings node name → absolute angle [rad] and speed [rad/s]; the returned
  torques [N m] are added at those nodes.  Costs a Python call per evaluation (see
  ``benchmarks/callbacks.py``).
- **numba** ``@numba.njit def f(t, angle, speed, torque)``: arrays by node index (the order of
  ``machine.node_names``); ``f`` *adds* its torques into ``torque`` (zeroed before each call).  It is
  compiled into the kernel (a few seconds, once per machine: the compiled kernel is cached, see
  :func:`vproto.sim.kernel.user_kernel`) and runs at native cost.

``vproto simulate MODEL ... --callback FILE.py:NAME`` loads ``NAME`` from ``FILE.py`` (repeatable).
"""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path
from types import MappingProxyType
from typing import Callable, Sequence

import numpy as np

from vproto.errors import ModelError, SimulationError

__all__ = ["load_callback", "is_numba", "PythonHook", "rigid_harmonics"]

HARMONIC_SAMPLES = 512  # samples per cycle of a callback on the rigid motion (orders up to 64 for 720 deg)


def is_numba(fn: Callable) -> bool:
    """``fn`` is a numba ``njit`` dispatcher (compiled into the kernel) rather than plain Python."""
    return hasattr(fn, "py_func") and hasattr(fn, "overloads")


def load_callback(spec: str) -> Callable:
    """``"FILE.py:NAME"`` → the callable ``NAME`` defined in ``FILE.py``."""
    path_text, sep, name = spec.rpartition(":")
    if not sep or not path_text or not name.isidentifier():
        raise ModelError(file=None, element="command line", field="--callback",
                         allowed="FILE.py:NAME, a Python file and the name of a function in it", given=spec)
    path = Path(path_text)
    if not path.is_file():
        raise ModelError(file=None, element="command line", field="--callback",
                         allowed="FILE.py:NAME with an existing Python file", given=spec)
    import hashlib

    mod_name = f"vproto_user_callback_{hashlib.sha256(str(path.resolve()).encode()).hexdigest()[:16]}"
    module_spec = importlib.util.spec_from_file_location(mod_name, path)
    module = importlib.util.module_from_spec(module_spec)
    previous = sys.modules.get(mod_name)
    sys.modules[mod_name] = module  # an imported module: numba's cached code finds its functions by module name
    try:
        module_spec.loader.exec_module(module)
    except Exception as exc:  # the user's file: report its error in one line
        if previous is None:
            del sys.modules[mod_name]
        else:
            sys.modules[mod_name] = previous
        raise ModelError(file=str(path), element="callback file", field=None, allowed="a Python file that imports",
                         given=f"<{type(exc).__name__}: {exc}>") from None
    fn = getattr(module, name, None)
    if not callable(fn):
        found = sorted(k for k, v in vars(module).items() if callable(v) and not k.startswith("_"))
        raise ModelError(file=str(path), element="callback file", field=name,
                         allowed=f"the name of a function in the file ({', '.join(found) or 'none found'})",
                         given=name)
    return fn


class PythonHook:
    """Runs plain-Python callbacks from MuJoCo's control callback and adds their torques.

    An exception in a callback cannot cross MuJoCo's C code: it is kept, the torques of that
    evaluation are zero, and :meth:`check` (after each step) raises it as a SimulationError.
    """

    def __init__(self, callbacks: Sequence[Callable], node_names: Sequence[str], A: np.ndarray) -> None:
        self.callbacks = list(callbacks)
        self.names = tuple(node_names)
        self.index = {n: i for i, n in enumerate(self.names)}
        self.A = A
        self.nv = A.shape[1]
        self.error: BaseException | None = None
        self.calls = 0

    def __call__(self, data) -> None:
        if self.error is not None:
            return
        try:
            theta = self.A @ data.qpos[:self.nv]
            omega = self.A @ data.qvel
            angle = MappingProxyType(dict(zip(self.names, theta.tolist())))
            speed = MappingProxyType(dict(zip(self.names, omega.tolist())))
            tau = np.zeros(len(self.names))
            t = float(data.time)
            for fn in self.callbacks:
                out = fn(t, angle, speed)
                if out is None:
                    continue
                for node, value in dict(out).items():
                    k = self.index.get(node)
                    if k is None:
                        raise KeyError(f"callback {_name(fn)} returned a torque for node {node!r}; the nodes are "
                                       f"{list(self.names)}")
                    v = float(value)
                    if not math.isfinite(v):
                        raise ValueError(f"callback {_name(fn)} returned the torque {v} at node {node!r} "
                                         f"at t = {t:.6g} s")
                    tau[k] += v
            data.qfrc_applied[:] += self.A.T @ tau
            self.calls += 1
        except BaseException as exc:  # noqa: BLE001 - re-raised by check()
            self.error = exc

    def check(self) -> None:
        if self.error is not None:
            exc = self.error
            raise SimulationError(f"a torque callback failed: {type(exc).__name__}: {exc}") from exc


def _name(fn: Callable) -> str:
    return getattr(fn, "__qualname__", None) or repr(fn)


def rigid_harmonics(callbacks: Sequence[Callable], machine, rpm: float):
    """The callbacks' torques on the rigid motion at ``rpm``, as ``[[excitation]]`` harmonics and a mean.

    Each callback is sampled over one cycle with every node at its rigid-body angle and speed; the
    cycle's harmonics become :class:`~vproto.model.machine.Excitation` records (order, amplitude, phase)
    and the mean a torque vector.  The periodic start solves the linear steady state with them, so
    a callback that is a function of time or crank angle starts settled, like a declared excitation.
    """
    from vproto.model.machine import MAX_ORDER, Excitation
    from vproto.model.rigid_motion import rigid_motion
    from vproto.units import rpm_to_rad_s

    names = machine.node_names
    u = rigid_motion(machine)
    omega = rpm_to_rad_s(rpm)
    N = HARMONIC_SAMPLES
    period = machine.cycle_angle / omega
    t = np.arange(N) * (period / N)
    tau = np.zeros((N, len(names)))
    index = {n: i for i, n in enumerate(names)}
    for fn in callbacks:
        try:
            _sample(fn, t, omega * u, names, index, tau)
        except SimulationError:
            raise
        except Exception as exc:  # the user's code: one line naming it
            raise SimulationError(f"torque callback {_name(fn)} failed on the rigid motion at {rpm:g} rev/min: "
                                  f"{type(exc).__name__}: {exc}") from exc
    if not np.all(np.isfinite(tau)):
        raise SimulationError("a torque callback returned a non-finite torque on the rigid motion at "
                              f"{rpm:g} rev/min")
    c = np.fft.rfft(tau, axis=0) * (2.0 / N)
    c[0] /= 2.0
    mean = c[0].real
    scale = max(float(np.abs(c[1:]).max(initial=0.0)), 1e-300)
    base = 2 * math.pi / machine.cycle_angle
    exc = []
    for j in range(1, N // 2):
        order = j * base
        if order > MAX_ORDER:
            break
        for i, node in enumerate(names):
            if abs(c[j, i]) > 1e-9 * scale:
                exc.append(Excitation(at=node, order=order, amplitude=float(abs(c[j, i])),
                                      phase=float(np.angle(c[j, i]))))
    return tuple(exc), mean


def _sample(fn: Callable, t: np.ndarray, speed: np.ndarray, names, index, tau: np.ndarray) -> None:
    """Add ``fn``'s torques on the rigid motion (node speeds ``speed``) at the times ``t`` into ``tau``."""
    for k, tk in enumerate(t):
        angle = speed * tk
        if is_numba(fn):
            out = np.zeros(len(names))
            fn(float(tk), angle.copy(), speed.copy(), out)
            tau[k] += out
            continue
        res = fn(float(tk), MappingProxyType(dict(zip(names, angle.tolist()))),
                 MappingProxyType(dict(zip(names, speed.tolist()))))
        for node, v in dict(res or {}).items():
            if node not in index:
                raise SimulationError(f"callback {_name(fn)} returned a torque for node {node!r}; the nodes are "
                                      f"{list(names)}")
            tau[k, index[node]] += float(v)
