"""The rigid-body motion of a train: the mean speed of every node per unit speed of the crank.

A train that turns as a whole (no twist in any shaft, every gear meshing)
moves along one vector ``u`` of node speeds: ``u[first node] = 1``, a shaft
or damper element passes the speed on unchanged, a gear ``between = [a, b]``
multiplies it by its ratio (``u_b = ratio · u_a``, with its sign), an elastic
``[[mesh]]`` by ``−r_a / r_b`` (its bearing translations stay at rest), and a node
group held to ground by a ``[[mount]]`` does not turn (``u = 0``).  ``u`` is
the null vector of the stiffness in the gear-reduced coordinates of the lumped
twin; it is computed here from the element graph, exactly and with its sign,
once, for everything that needs it (initial speeds of the time domain,
reference speeds of absolute dampers, the mean-speed hold, the order
analysis).  A loop of shafts and gears whose ratios multiply to anything but
1 cannot turn at all; :func:`propagate` reports it.
"""

from __future__ import annotations

import math
from typing import Iterable

import numpy as np
from vproto.errors import UsageError

# "Machine" in the annotations is vproto.model.machine.Machine, named, not imported: machine imports this module
__all__ = ["rigid_motion", "node_inertias", "rigid_inertia", "tuned_governor", "check_turns", "rigid_body_mode_count", "propagate", "links", "driveline_links", "held_nodes",
           "free_planetaries", "RATIO_TOLERANCE"]

RATIO_TOLERANCE = 1e-9  # relative mismatch of two paths' speed factors that counts as a contradiction


def _join(nodes: list[str], links: Iterable[tuple[str, str, float, object]]) -> tuple[dict, tuple | None]:
    """Weighted union-find over ``links`` ``(a, b, ratio, element)``: each node's group root and factor
    (``u_node = factor · u_root``), and the first contradicting link as ``(element, ratio it would
    need)`` or ``None``.  Links of ratio 1 (shafts) are joined first, so a contradiction names a gear
    of the loop whenever the loop has one."""
    parent = {n: n for n in nodes}
    to_parent = {n: 1.0 for n in nodes}  # u_n = to_parent[n] · u_parent[n]

    def find(n: str) -> tuple[str, float]:
        f = 1.0
        while parent[n] != n:
            f *= to_parent[n]
            n = parent[n]
        return n, f

    conflict = None
    for a, b, r, el in sorted(links, key=lambda link: link[2] != 1.0):
        ra, fa = find(a)  # u_a = fa · u_ra
        rb, fb = find(b)
        if ra == rb:
            if conflict is None and abs(fb - r * fa) > RATIO_TOLERANCE * max(abs(fb), abs(r * fa)):
                conflict = (el, fb / fa)
            continue
        parent[rb] = ra  # u_b = r u_a: u_rb = u_b / fb = r fa / fb · u_ra
        to_parent[rb] = r * fa / fb
    return {n: find(n) for n in nodes}, conflict


def propagate(nodes: Iterable[str], links: Iterable[tuple[str, str, float, object]],
              grounded: Iterable[str] = ()) -> tuple[dict[str, float], tuple | None]:
    """Speed factors along ``links`` ``(a, b, ratio, element)`` (``u_b = ratio · u_a``).

    Each connected group has factor 1 at its first node in ``nodes`` order
    (0 throughout when it holds a ``grounded`` node).  Returns the factors and
    ``None``, or, for a loop that cannot turn, ``(element, ratio it would
    need)`` (see :func:`_join`).
    """
    nodes = list(nodes)
    roots, conflict = _join(nodes, links)
    held = {roots[n][0] for n in grounded if n in roots}
    first: dict[str, float] = {}  # per group: the factor of its first node
    for n in nodes:
        first.setdefault(roots[n][0], roots[n][1])
    factor = {n: 0.0 if root in held else f / first[root] for n, (root, f) in roots.items()}
    return factor, conflict


def links(machine: "Machine") -> list[tuple[str, str, float, object]]:
    """The speed-passing elements of a machine: shafts (incl. couplings and damper fluids) and tuned
    dampers with factor 1, gears with their ratio."""
    out: list[tuple[str, str, float, object]] = [(s.between[0], s.between[1], 1.0, s) for s in machine.shafts]
    out += [(t.at, t.name, 1.0, t) for t in machine.tuned_dampers]
    out += [(g.between[0], g.between[1], float(g.ratio), g) for g in machine.gears]
    # an elastic mesh in contact turns its nodes like a gear of ratio -r_a/r_b (bearings at rest)
    out += [(m.between[0], m.between[1], float(m.ratio), m) for m in getattr(machine, "meshes", ())]
    return out + driveline_links(machine)


def driveline_links(machine: "Machine") -> list[tuple[str, str, float, object]]:
    """Variators at their held ratio (input -> roller ``R1``, roller -> output ``R2``), locked clutches
    (ratio 1), and each planetary set that a locked clutch reduces to one ratio: two of its members locked
    together (it turns as one), or one held by a locked brake (a fixed-axis gear between the other two).
    A planetary with all three members free has two degrees of freedom: no pairwise link."""
    out: list[tuple[str, str, float, object]] = []
    for v in getattr(machine, "variators", ()):
        r1, r2 = v.stage_ratios()
        out += [(v.input, v.roller, r1, v), (v.roller, v.output, r2, v)]
    locked = [c for c in getattr(machine, "clutches", ()) if c.locked]
    out += [(c.between[0], c.between[1], 1.0, c) for c in locked if not c.is_brake]
    held = {c.between[0] for c in locked if c.is_brake}
    joined = {frozenset(c.between) for c in locked if not c.is_brake}
    for p in getattr(machine, "planetaries", ()):
        zs, zr = float(p.sun_teeth), float(p.ring_teeth)
        if any(frozenset(pair) in joined for pair in ((p.sun, p.ring), (p.sun, p.carrier), (p.ring, p.carrier))):
            out += [(p.sun, p.carrier, 1.0, p), (p.ring, p.carrier, 1.0, p)]
        elif p.ring in held:
            out.append((p.sun, p.carrier, zs / (zs + zr), p))
        elif p.sun in held:
            out.append((p.ring, p.carrier, zr / (zs + zr), p))
        elif p.carrier in held:
            out.append((p.sun, p.ring, -zs / zr, p))
    return out


def held_nodes(machine: "Machine") -> list[str]:
    """Nodes held to ground by locked brakes (clutches ``between = [node, "ground"]``)."""
    return [c.between[0] for c in getattr(machine, "clutches", ()) if c.locked and c.is_brake]


def free_planetaries(machine: "Machine") -> list:
    """The planetary sets no locked clutch reduces to one ratio (see :func:`driveline_links`)."""
    reduced = {id(link[3]) for link in driveline_links(machine)}
    return [p for p in getattr(machine, "planetaries", ()) if id(p) not in reduced]


def rigid_motion(machine: "Machine") -> np.ndarray:
    """Mean speed of each node (``machine.node_names`` order) per unit speed of the first node."""
    factor, conflict = propagate(machine.node_names, links(machine),
                                 list(getattr(machine, "grounded_nodes", ())) + held_nodes(machine))
    if conflict is not None:  # Machine validation refuses such trains; reached only by hand-made objects
        raise UsageError(f"machine {machine.name!r}: element {conflict[0]!r} closes a loop that cannot turn")
    return np.array([factor[n] for n in machine.node_names])


def node_inertias(machine: "Machine") -> np.ndarray:
    """Each node's lumped inertia [kg m²] (``machine.node_names`` order): its own, plus the mean
    equivalent inertia of the cylinders on it (the lumped twin's diagonal, :mod:`vproto.lumped.twin`)."""
    J = np.array([machine.inertia_of(x) for x in machine.node_names], dtype=float)
    idx = {n: i for i, n in enumerate(machine.node_names)}
    for cyl in machine.cylinders:
        J[idx[cyl.at]] += cyl.mean_inertia
    for el in getattr(machine, "elements", ()):  # the element protocol: a valve train's mean inertia
        for node, inertia in el.inertias():
            J[idx[node]] += inertia
    return J


def rigid_inertia(machine: "Machine", at: str | None = None) -> float:
    """Inertia [kg m²] of the rigid train referred to node ``at`` (default the flywheel): Σ Jᵢ (uᵢ/u_at)²,
    the gear ratios squared (bearing translations and held nodes at rest), the coordinates the elements add
    included (each its factor times its node's motion)."""
    at = at or machine.flywheel
    u = rigid_motion(machine)
    u = u / u[machine.node_names.index(at)]  # per unit rotation of `at`
    index = {n: i for i, n in enumerate(machine.node_names)}
    extra = sum(c.inertia * (c.factor * u[index[c.follows]]) ** 2 for c in getattr(machine, "element_coordinates", ()))
    return float(np.sum(node_inertias(machine) * u**2)) + extra


def tuned_governor(machine: "Machine", frequency_hz: float, damping_ratio: float,
                   at: str | None = None) -> tuple[float, float]:
    """(stiffness, damping) giving the rigid train a governor mode at ``frequency_hz`` with ``damping_ratio``."""
    J = rigid_inertia(machine, at)
    k = J * (2 * math.pi * frequency_hz) ** 2
    return k, 2 * damping_ratio * math.sqrt(k * J)


def check_turns(machine: "Machine") -> None:
    """Refuse a train whose first node (the driver's reference) cannot turn: locked brakes or mounts hold
    the group it belongs to, through locked clutches and planetaries (a CVT with both range clutches locked:
    the planetary locked as one and braked).  The message names what holds it, before any solve."""
    from vproto.errors import ModelError

    first = machine.node_names[0]
    factor, _ = propagate(machine.node_names, links(machine), list(getattr(machine, "grounded_nodes", ())) + held_nodes(machine))
    if factor[first] != 0.0:
        return
    roots, _ = _join(list(machine.node_names), links(machine))
    group = roots[first][0]
    brakes = [c for c in getattr(machine, "clutches", ()) if c.locked and c.is_brake and roots[c.between[0]][0] == group]
    mounts = [(e, n) for e in getattr(machine, "elements", ()) for n in e.grounded() if roots[n][0] == group]
    joints = [c.name for c in getattr(machine, "clutches", ()) if c.locked and not c.is_brake
              and roots[c.between[0]][0] == group]
    holder = (f"[[clutch]] '{brakes[0].name}'", "state") if brakes else (mounts[0][0].label, "at")
    what = ", ".join([f"the locked brake '{c.name}' ({c.between[0]} to ground)" for c in brakes]
                     + [f"the {e.table} at '{n}'" for e, n in mounts])
    through = f" through the locked clutch{'es' if len(joints) > 1 else ''} {', '.join(map(repr, joints))}" if joints else ""
    raise ModelError(file=machine.source, element=holder[0], field=holder[1],
                     allowed=(f"a train that turns: {what} hold{'s' if len(brakes) + len(mounts) == 1 else ''} "
                              f"'{first}' and everything joined to it{through} at rest; open one of them "
                              "(state = \"open\")"),
                     given="locked" if brakes else mounts[0][1])


def rigid_body_mode_count(machine: "Machine") -> int:
    """Zero-frequency modes of the lumped twin, from the structure: the node groups joined by
    stiffness (shafts with k > 0, tuned-damper rubbers, gears) that no ``[[mount]]`` spring holds.

    A viscous-damper ring coupled by damping only is a group of its own (it turns freely against
    its housing in the undamped analysis).
    """
    stiff = [link for link in links(machine) if getattr(link[3], "stiffness", 1.0) != 0.0]
    roots, _ = _join(list(machine.node_names), stiff)
    held = {roots[n][0] for n in getattr(machine, "grounded_nodes", ())} | {roots[n][0] for n in held_nodes(machine)}
    groups = {root for root, _ in roots.values()} - held
    # a free planetary set joins its members' groups by one constraint (two degrees of freedom out of three)
    for p in free_planetaries(machine):
        free = {roots[n][0] for n in p.nodes} - held
        if len(free) == len({roots[n][0] for n in p.nodes}) == 3:
            groups -= {next(iter(free))}
    return len(groups)
