"""The air engine's lumped twin at an operating point: ``vproto modes air_engine``.

The MuJoCo mechanism (the air engine's machine of kinds, :func:`vproto.model.air_engine_machine.air_engine_machine`, as the
common build makes it) has nine joints: crank, rod, piston, camshaft and, per valve, follower, rocker
and valve.  The slider-crank loop and the timing gears are equality constraints (rigid as designed;
their ``solref`` softness is a numerical stabilisation, critically damped), so the mechanism has
**seven degrees of freedom**, the coordinates of this twin::

    crank              θ [rad]   crank + flywheel + rod + piston + camshaft (geared 1:1, q_cam = −θ)
    <v>/follower       y_f [m]   follower with its pushrod, lift from the cam's base circle
    <v>/rocker         ψ [rad]   rocker angle (pushrod end up for ψ > 0)
    <v>/valve          y_v [m]   valve lift from the seat

Inertia: the crank train's reduced inertia ``J(θ)`` at the operating crank angle from the
bodies as built (crank, flywheel and camshaft inertias, the piston body's mass times
``(dx/dθ)²``, the rod's mass at its centre of mass and its own inertia ``m (0.3 l)²`` turning
at ``dα/dθ``); the follower and valve masses; the rocker inertia.

Stiffness and damping are the exact linearisation of the compiled kernel's force laws
(:mod:`vproto.sim.kernel`) and the joint springs at the operating point: each
contact (cam on follower, pushrod on rocker, rocker on valve across the lash, valve on its
seat) that carries load there adds ``k ∇δ ∇δᵀ + F ∇²δ`` to ``K`` (penalty stiffness, the gap's
gradient, the contact force times its curvature: ``S''`` on the cam, ``± a sin ψ`` on the rocker)
and ``c ∇δ ∇δᵀ`` to ``C``; an open contact adds nothing.  The cam contact couples the follower
to the crank through ``∂δ/∂θ = S'(θ)`` — zero on the base circle and at full lift.  Joint
springs: follower, rocker return and valve springs, and the 5 % internal damping of the
follower and valve springs.  The crank's damping is the slope of the load and friction laws at
the operating speed ``rpm`` (``M_f tanh(ω/ω_s)`` has slope ``M_f/ω_s`` at rest, none at speed).

Operating point: the mechanism frozen at a crank angle (velocities zero) with the valve trains
in static equilibrium on their springs and contacts (solved here, the small penetrations
included).  The default angle is the middle of the longest stretch of the revolution with both
cams on their base circles — both valves seated, the lash open — which
:func:`seated_crank_angle` finds from the timing (352.5° for ``examples/air_engine.toml``).
Not in the twin: the cylinder gas (its trapped-gas spring on the crank, about 1 Hz, is a
process the crank turns through within a revolution, not an elastic element), and the
inertial loads of a valve train following its cam at speed (``S'' ω²``).

The crank train has no restoring stiffness on the base circle: it is the rigid-body mode.  On a
cam flank the follower spring and the cam torque's slope give it a tiny quasi-static stiffness
(of either sign, below 1 Hz), still counted as the rigid-body mode.  Modes are computed per
coupled group of coordinates, so the identical intake and exhaust trains do not mix in a shape.
Shapes are on the nodes ``crank`` [rad], ``camshaft`` [rad], ``<v>/follower`` and ``<v>/valve``
[m] and ``<v>/rocker`` as the travel of its pushrod end ``a ψ`` [m], so a valve train's shape
compares lengths with lengths.

Imports no MuJoCo, numba, matplotlib or rerun.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from vproto.controllers.air_engine import cam_lift
from vproto.errors import ModelError, UsageError
from vproto.lumped.modes import Mode, ModalResult, modal_analysis
from vproto.model.air_engine import (
    ROCKER_SPRING_STIFFNESS,
    ROD_GYRATION,
    SPRING_DAMPING_RATIO,
    AirEngine,
    Valve,
)
from vproto.units import RPM_PER_RAD_S

__all__ = ["AirEngineTwin", "air_engine_twin", "air_engine_modes", "seated_crank_angle", "crank_train_inertia",
           "valve_equilibrium",
           "VALVES", "CONTACTS"]

VALVES = ("intake", "exhaust")
REFERENCE = {"intake": 0.0, "exhaust": math.pi}  # the dead centre each valve's advance is counted from
CONTACTS = ("cam", "push", "valve", "seat")  # cam on follower, pushrod on rocker, rocker on valve, valve on seat
_PARTS = ("follower", "rocker", "valve")
_RIGID_SEPARATION = 1e-4  # the crank's quasi-static |ω²| must stay below this times the next one


@dataclass(frozen=True, eq=False)
class AirEngineTwin:
    """Linear model ``M q̈ + C q̇ + K q = 0`` of the air engine about an operating point.

    ``coordinates`` are the joint names of the MuJoCo build (radians for ``crank`` and the
    rockers, metres otherwise); ``qpos`` the operating point's joint positions, ``contact_forces``
    the load of each valve-train contact there (``"intake/cam"`` ..., 0 = open).  Node shapes:
    ``node_angles = transform @ q`` in ``node_names`` order.
    """

    engine: AirEngine
    crank_angle: float  # [rad]
    speed: float  # [rad/s], for the crank's damping
    coordinates: tuple[str, ...]
    node_names: tuple[str, ...]
    M: np.ndarray
    K: np.ndarray
    C: np.ndarray
    transform: np.ndarray
    qpos: dict[str, float]
    contact_forces: dict[str, float]

    def groups(self) -> list[list[int]]:
        """Indices of the coordinates that are coupled (by M, K or C), the crank's group first."""
        n = len(self.coordinates)
        linked = (np.abs(self.M) + np.abs(self.K) + np.abs(self.C)) > 0.0
        seen: set[int] = set()
        out = []
        for start in range(n):
            if start in seen:
                continue
            stack, group = [start], []
            seen.add(start)
            while stack:
                i = stack.pop()
                group.append(i)
                for j in np.flatnonzero(linked[i]):
                    if int(j) not in seen:
                        seen.add(int(j))
                        stack.append(int(j))
            out.append(sorted(group))
        return out

    def modes(self) -> ModalResult:
        """Flexible modes (ascending) and the crank train's rigid-body mode, as a :class:`ModalResult`."""
        modes: list[Mode] = []
        for group in self.groups():
            ix = np.ix_(group, group)
            rigid = 1 if 0 in group else 0
            if rigid:
                self._check_rigid(group)
            res = modal_analysis(self.M[ix], self.K[ix], self.C[ix], self.transform[:, group], self.node_names,
                                 engine="lumped", machine_name=self.engine.name, rigid_modes=rigid)
            modes += [replace(m, shape={k: x + 0.0 for k, x in m.shape.items()}) for m in res.modes]  # no −0.0
        modes.sort(key=lambda m: m.frequency_hz)
        return ModalResult(engine="lumped", node_names=self.node_names, modes=tuple(modes), rigid_body_modes=1,
                           machine_name=self.engine.name)

    def _check_rigid(self, group: list[int]) -> None:
        import scipy.linalg

        ix = np.ix_(group, group)
        w2 = scipy.linalg.eigh(self.K[ix], self.M[ix], eigvals_only=True)
        if len(w2) > 1 and abs(w2[0]) > _RIGID_SEPARATION * w2[1]:  # pragma: no cover - needs a tiny crank train
            raise ModelError(file=self.engine.source, element="[[inertia]] 'flywheel'", field="inertia",
                             allowed=("a crank train much heavier than the valve trains: at this crank angle its "
                                      f"quasi-static mode ({math.sqrt(abs(w2[0])) / (2 * math.pi):.3g} Hz) is not "
                                      "separated from the valve trains'"), given=self.engine.geometry.flywheel_inertia)


def crank_train_inertia(engine: AirEngine, theta: float) -> float:
    """Reduced inertia [kg m²] of the crank train at crank angle θ, from the bodies as built.

    Crank, flywheel and camshaft (1:1) inertias, the piston body's ``m_p (dx/dθ)²``, the rod's
    mass at its centre of mass ``m |d r_G/dθ|²`` and its own inertia ``m (0.3 l)² (dα/dθ)²``.
    """
    g = engine.geometry
    r, l = g.crank_radius, g.rod_length
    c = g.rod_com * l
    s, co = math.sin(theta), math.cos(theta)
    sa = -r * s / l  # rod's absolute angle α: r sin θ + l sin α = 0 (small end on the cylinder axis)
    ca = math.sqrt(1.0 - sa * sa)
    da = -r * co / (l * ca)  # dα/dθ
    # pin r (sin θ, cos θ); small end at height r cos θ + l cos α; piston travel x = r + l − that height
    dx = r * s + l * sa * da
    dgx = r * co + c * ca * da  # rod centre of mass: pin + c (sin α, cos α)
    dgz = -r * s - c * sa * da
    m_rod = g.rod_mass
    return (g.crank_inertia + g.flywheel_inertia + g.camshaft_inertia + g.piston_mass * dx * dx
            + m_rod * (dgx * dgx + dgz * dgz) + m_rod * (ROD_GYRATION * l) ** 2 * da * da)


def _events(engine: AirEngine) -> list[tuple[float, float]]:
    """Each cam's lift event on the crank circle: (start, length) [rad]."""
    out = []
    for v in VALVES:
        t = getattr(engine, f"{v}_valve").timing(REFERENCE[v])
        out.append(((t.reference - t.advance) % (2 * math.pi), t.duration))
    return out


def seated_crank_angle(engine: AirEngine) -> float:
    """The crank angle [rad, in 0…2π) in the middle of the longest stretch with both cams on their
    base circles; the middle of the shortest overlap of lifts if there is none."""
    two_pi = 2 * math.pi
    ev = sorted(_events(engine))
    # merge the events on the unrolled circle (two turns cover every wrap-around)
    spans = sorted([(s + k * two_pi, s + k * two_pi + w) for s, w in ev for k in (0, 1)])
    merged: list[list[float]] = []
    for a, b in spans:
        if merged and a <= merged[-1][1]:
            merged[-1][1] = max(merged[-1][1], b)
        else:
            merged.append([a, b])
    gaps = [(merged[i + 1][0] - merged[i][1], merged[i][1]) for i in range(len(merged) - 1)]
    if gaps:
        length, start = max(gaps)
        return (start + 0.5 * length) % two_pi
    # no common base circle (the events cover the revolution): where the follower lifts sum least
    grid = np.linspace(0.0, two_pi, 3600, endpoint=False)
    total = sum(cam_lift(grid, getattr(engine, f"{v}_valve").timing(REFERENCE[v]))[0] for v in VALVES)
    return float(grid[int(np.argmin(total))])


def _gaps(valve: Valve, s: float, ds: float, q: np.ndarray) -> list[tuple[float, np.ndarray, np.ndarray]]:
    """The four contacts' (penetration δ, ∇δ, ∇²δ) in the coordinates (θ, y_f, ψ, y_v)."""
    yf, psi, yv = q
    a, b = valve.pushrod_arm, valve.valve_arm
    sp, cp = math.sin(psi), math.cos(psi)
    z3 = np.zeros((4, 4))
    h1, h2, h3 = z3.copy(), z3.copy(), z3.copy()
    h2[2, 2] = a * sp
    h3[2, 2] = -b * sp
    return [
        (s - yf, np.array([ds, -1.0, 0.0, 0.0]), h1),  # cam on follower (h1[0, 0] = S'' is set by the caller)
        (yf - a * sp, np.array([0.0, 1.0, -a * cp, 0.0]), h2),  # pushrod on rocker
        (b * sp - valve.lash - yv, np.array([0.0, 0.0, b * cp, -1.0]), h3),  # rocker on valve, across the lash
        (-yv, np.array([0.0, 0.0, 0.0, -1.0]), z3),  # valve on its seat
    ]


def _spring_forces(valve: Valve, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Joint springs with preload (the build's springref = −preload/k): forces and stiffness on (y_f, ψ, y_v)."""
    k = np.array([valve.follower_spring_stiffness, ROCKER_SPRING_STIFFNESS, valve.spring_stiffness])
    pre = np.array([valve.follower_preload, valve.rocker_preload, valve.spring_preload])
    return -k * q - pre, k


def _energy(valve: Valve, s: float, ds: float, q: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """Potential energy of one valve train (springs with preload, penalty contacts ``½ k δ₊²``),
    its gradient ``−Q`` and its Hessian, in ``(y_f, ψ, y_v)``."""
    Q, ks = _spring_forces(valve, q)
    pre = np.array([valve.follower_preload, valve.rocker_preload, valve.spring_preload])
    E = float(0.5 * ks @ (q * q) + pre @ q)
    H = np.diag(ks).astype(float)
    kc = valve.contact_stiffness
    for delta, g, h in _gaps(valve, s, ds, q):
        if delta > 0.0:
            E += 0.5 * kc * delta * delta
            Q -= kc * delta * g[1:]
            H += kc * np.outer(g[1:], g[1:]) + kc * delta * h[1:, 1:]
    return E, -Q, H


def valve_equilibrium(valve: Valve, theta: float, reference: float) -> tuple[np.ndarray, np.ndarray]:
    """Static equilibrium ``(y_f, ψ, y_v)`` of one valve train with the cam at crank angle θ, and the
    four contact forces [N] (cam, push, valve, seat; 0 = open): the minimum of the potential energy
    of the kernel's penalty contacts and the joint springs (Newton with a backtracking line search,
    from the kinematic position)."""
    s, ds, _ = cam_lift(theta, valve.timing(reference))
    a, b = valve.pushrod_arm, valve.valve_arm
    psi0 = math.asin(min(1.0, s / a))
    q = np.array([s, psi0, max(0.0, b * math.sin(psi0) - valve.lash)])
    kc = valve.contact_stiffness
    tol = 1e-9 * (valve.spring_preload + valve.follower_preload + 1.0) / kc  # [m]: 1e-9 of a penetration
    for _ in range(100):
        E, grad, H = _energy(valve, s, ds, q)
        step = -np.linalg.solve(H, grad)
        if np.max(np.abs(step * np.array([1.0, a, 1.0]))) < tol:
            q = q + step
            break
        t = 1.0
        while t > 1e-6 and _energy(valve, s, ds, q + t * step)[0] > E + 1e-4 * t * float(grad @ step):
            t *= 0.5
        q = q + t * step
    else:  # pragma: no cover - the energy is convex near the contacts, Newton ends in a few steps
        raise ModelError(file=None, element="[valve]", field="contact_stiffness",
                         allowed="a valve train with a static equilibrium at this crank angle",
                         given=valve.contact_stiffness)
    forces = np.array([max(0.0, kc * d) for d, _, _ in _gaps(valve, s, ds, q)])
    return q, forces


def air_engine_twin(engine: AirEngine, *, crank_angle: float | None = None, rpm: float | None = None) -> AirEngineTwin:
    """The lumped twin of ``engine`` at ``crank_angle`` [rad] (default :func:`seated_crank_angle`),
    the crank's damping at ``rpm`` (default the ``[air_engine_runs] validation_speed``)."""
    if not isinstance(engine, AirEngine):
        raise UsageError(f"air_engine_twin takes an AirEngine, got {type(engine).__name__}")
    theta = seated_crank_angle(engine) if crank_angle is None else float(crank_angle)
    if not math.isfinite(theta):
        raise UsageError(f"crank_angle must be a finite angle [rad], got {crank_angle!r}")
    theta = theta % (2 * math.pi)
    w = engine.studies.validation_speed if rpm is None else float(rpm) / RPM_PER_RAD_S
    if not (math.isfinite(w) and w >= 0.0):
        raise UsageError(f"rpm must be a speed >= 0 rev/min, got {rpm!r}")
    coords = ["crank"] + [f"{v}/{p}" for v in VALVES for p in _PARTS]
    n = len(coords)
    M, K, C = np.zeros((n, n)), np.zeros((n, n)), np.zeros((n, n))
    M[0, 0] = crank_train_inertia(engine, theta)
    ld, fr = engine.load, engine.friction
    sech2 = 1.0 / math.cosh(min(w / fr.smoothing_speed, 350.0)) ** 2
    C[0, 0] = (ld.constant + fr.constant) / fr.smoothing_speed * sech2 + ld.linear + 2.0 * ld.quadratic * w + fr.viscous
    nodes = ["crank", "camshaft"] + coords[1:]
    T = np.zeros((len(nodes), n))
    T[0, 0], T[1, 0] = 1.0, -1.0  # the camshaft joint turns at −θ (external mesh)
    qpos: dict[str, float] = {"crank": theta, "camshaft": -theta}
    forces: dict[str, float] = {}
    for j, v in enumerate(VALVES):
        valve: Valve = getattr(engine, f"{v}_valve")
        ix = [0, 1 + 3 * j, 2 + 3 * j, 3 + 3 * j]  # (θ, y_f, ψ, y_v) of this valve in the twin
        q, f = valve_equilibrium(valve, theta, REFERENCE[v])
        s, ds, d2s = cam_lift(theta, valve.timing(REFERENCE[v]))
        cd = valve.contact_damping()
        kc = valve.contact_stiffness
        sub_K, sub_C = np.zeros((4, 4)), np.zeros((4, 4))
        for name, fk, (_, g, h) in zip(CONTACTS, f, _gaps(valve, s, ds, q)):
            forces[f"{v}/{name}"] = float(fk)
            if fk <= 0.0:
                continue
            if name == "cam":
                h = h.copy()
                h[0, 0] = d2s
            sub_K += kc * np.outer(g, g) + fk * h
            sub_C += cd[name] * np.outer(g, g)
        _, ks = _spring_forces(valve, q)
        sub_K[1:, 1:] += np.diag(ks)
        sub_C[1, 1] += 2.0 * SPRING_DAMPING_RATIO * math.sqrt(valve.follower_spring_stiffness * valve.follower_mass)
        sub_C[3, 3] += 2.0 * SPRING_DAMPING_RATIO * math.sqrt(valve.spring_stiffness * valve.valve_mass)
        K[np.ix_(ix, ix)] += sub_K
        C[np.ix_(ix, ix)] += sub_C
        M[ix[1], ix[1]] = valve.follower_mass
        M[ix[2], ix[2]] = valve.rocker_inertia
        M[ix[3], ix[3]] = valve.valve_mass
        for k, p in enumerate(_PARTS):
            T[2 + 3 * j + k, ix[1 + k]] = valve.pushrod_arm if p == "rocker" else 1.0
            qpos[f"{v}/{p}"] = float(q[k])
    return AirEngineTwin(engine=engine, crank_angle=theta, speed=w, coordinates=tuple(coords), node_names=tuple(nodes),
                         M=M, K=0.5 * (K + K.T), C=0.5 * (C + C.T), transform=T, qpos=qpos, contact_forces=forces)


def air_engine_modes(engine: AirEngine, *, crank_angle: float | None = None, rpm: float | None = None) -> ModalResult:
    """``air_engine_twin(engine, crank_angle=..., rpm=...).modes()``."""
    return air_engine_twin(engine, crank_angle=crank_angle, rpm=rpm).modes()
