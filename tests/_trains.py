"""Generated drive trains for the time-domain tests: random chains with gears of either sign.

``geared_train(seed, ...)`` draws a chain of inertias and shafts with one or
two rigid gears, each with shafts on both sides (so some shafts lie beyond
every gear), stiffness-proportional shaft damping that gives the first mode
the requested damping ratio, and harmonic excitations of orders 1 and 2 on
both sides of every gear.  ``compare(machine, rpm, ...)`` runs the MuJoCo
time domain and the lumped twin's forced response at the same speed and
returns both sets of order amplitudes.
"""

from __future__ import annotations

import math

import numpy as np

from vproto.lumped.excitation import excited_orders
from vproto import Bearing, Damper, Excitation, Gear, Inertia, Machine, Mesh, Shaft


def geared_train(seed: int, *, gears: int = 1, zeta: float = 0.015, signs: tuple[int, ...] | None = None,
                 f1_range: tuple[float, float] = (25.0, 70.0)) -> Machine:
    """A random chain: ``gears`` gear meshes, 2-3 nodes in every gear group, first mode in ``f1_range``."""
    rng = np.random.default_rng(seed)
    groups = gears + 1
    sizes = rng.integers(2, 4, size=groups)
    names: list[str] = []
    inertias = []
    shafts = []
    gear_list = []
    for g in range(groups):
        group = [f"g{g}n{k}" for k in range(sizes[g])]
        for n in group:
            inertias.append(Inertia(name=n, inertia=float(10 ** rng.uniform(-1.5, 0.5))))
        for a, b in zip(group, group[1:]):
            shafts.append([f"s_{a}_{b}", a, b, float(10 ** rng.uniform(4.5, 5.5))])
        if names:
            sign = signs[g - 1] if signs is not None else int(rng.choice([-1, 1]))
            ratio = sign * float(rng.uniform(1.5, 4.0)) ** float(rng.choice([-1, 1]))
            gear_list.append(Gear(between=(names[-1], group[0]), ratio=ratio))
        names.extend(group)
    # scale the stiffnesses so that the first flexible mode lands in f1_range, then damp it
    base = Machine(name="probe", inertias=tuple(inertias),
                   shafts=tuple(Shaft(name=s[0], between=(s[1], s[2]), stiffness=s[3]) for s in shafts),
                   gears=tuple(gear_list))
    from vproto.lumped.twin import LumpedTwin

    f1 = float(LumpedTwin.from_machine(base).natural_frequencies_hz[0])
    target = float(rng.uniform(*f1_range))
    scale = (target / f1) ** 2
    beta = 2.0 * zeta / (2.0 * math.pi * target)  # c = beta k: zeta_1 = beta w_1 / 2
    excitations = []
    for g in range(groups):
        first = f"g{g}n0"
        last = f"g{g}n{sizes[g] - 1}"
        excitations.append(Excitation(at=first, order=1.0, amplitude=float(rng.uniform(50, 200)),
                                      phase=float(rng.uniform(0, 2 * math.pi))))
        excitations.append(Excitation(at=last, order=2.0, amplitude=float(rng.uniform(20, 100)),
                                      phase=float(rng.uniform(0, 2 * math.pi))))
    from vproto.model.machine import AnalysisSettings

    return Machine(name=f"train{seed}", inertias=tuple(inertias),
                   shafts=tuple(Shaft(name=s[0], between=(s[1], s[2]), stiffness=s[3] * scale,
                                      damping=beta * s[3] * scale) for s in shafts),
                   gears=tuple(gear_list), elements=tuple(excitations),
                   analysis=AnalysisSettings(strokes=2))


def resonance_rpm(machine: Machine, order: float) -> float:
    """Speed [rev/min] at which ``order`` meets the first flexible mode."""
    from vproto.lumped.twin import LumpedTwin

    return 60.0 * float(LumpedTwin.from_machine(machine).natural_frequencies_hz[0]) / order


def compare(machine: Machine, rpm: float, *, cycles: int | None = None, **config) -> tuple[np.ndarray, np.ndarray]:
    """(time domain, frequency domain) order amplitudes [rad], both (n_orders, n_nodes)."""
    import vproto
    from vproto.lumped.order_analysis import order_analysis, settling_cycles
    from vproto.sim.runtime import SimConfig, simulate

    n = cycles if cycles is not None else settling_cycles(machine, rpm) + 20
    run = simulate(machine, SimConfig(rpm=rpm, cycles=n, **config))
    td = order_analysis(run, machine, orders=excited_orders(machine))
    fd = vproto.sweep(machine, [rpm], orders=td.orders)
    return np.abs(td.response), np.abs(fd.response[0])


def meshed_train(seed: int, *, meshes: int = 1, bearings: bool = True, zeta_scale: float = 1.0) -> Machine:
    """Chains of 2-3 nodes joined by `meshes` elastic meshes (either wheel the larger, either order
    in `between`), bearings on a random subset of the mesh nodes, light damping everywhere."""
    rng = np.random.default_rng(seed)
    inertias, shafts, mesh_list, bearing_list, dampers = [], [], [], [], []
    chains = []
    for g in range(meshes + 1):
        chain = [f"c{g}n{k}" for k in range(int(rng.integers(2, 4)))]
        chains.append(chain)
        for n in chain:
            inertias.append(Inertia(name=n, inertia=float(10 ** rng.uniform(-1, 1))))
        for a, b in zip(chain, chain[1:]):
            k = float(10 ** rng.uniform(5, 6))
            shafts.append(Shaft(name=f"s_{a}_{b}", between=(a, b), stiffness=k, damping=zeta_scale * 1e-4 * k))
    for g in range(meshes):
        a = chains[g][int(rng.integers(len(chains[g])))]
        b = chains[g + 1][0]
        ra, rb = float(rng.uniform(0.05, 0.5)), float(rng.uniform(0.05, 0.5))
        pair = (a, b) if rng.random() < 0.5 else (b, a)
        radii = (ra, rb) if pair[0] == a else (rb, ra)
        kt = float(10 ** rng.uniform(7.5, 9))
        mesh_list.append(Mesh(between=pair, pitch_radius=radii, stiffness=kt, damping=zeta_scale * 2e-5 * kt))
        for n in pair:
            if bearings and n not in {x.at for x in bearing_list} and rng.random() < 0.7:
                kb = float(10 ** rng.uniform(7.5, 9))
                bearing_list.append(Bearing(at=n, mass=float(10 ** rng.uniform(0.5, 2)), stiffness=kb,
                                            damping=zeta_scale * 3e-5 * kb))
    dampers.append(Damper(at=chains[0][0], damping=zeta_scale * 0.5))
    return Machine(name=f"meshed{seed}", inertias=tuple(inertias), shafts=tuple(shafts), meshes=tuple(mesh_list),
                   bearings=tuple(bearing_list), elements=tuple(dampers))
