"""The torque each gear carries in a sweep, mean and vibratory: what the gear hammer check reads.

Gear hammer is the teeth leaving contact: the vibratory torque through a gear reaching its mean torque, so
that the tooth load reverses once a cycle.  The check (:meth:`vproto.results.sweep.SweepResult.gear_checks`)
compares the two at every speed; this module gives them, for every rigid ``[[gear]]`` and elastic
``[[mesh]]`` that is a bridge of the train (removing it cuts the train in two: the side of the first node,
where the speed is held, and the far side).

- **Mean torque**, on the gear's far-side node: the far side's cycle-mean torques
  (:func:`vproto.lumped.excitation.mean_torques`: a propeller's, a load's, cylinders' gas) referred to that
  node by their speed ratios, with the opposite sign, ``T̄ = −Σ_far (u_n / u_g) T̄_n``: at constant speed the
  gear balances what lies beyond it; the first node's side takes the rest (the speed hold of every run).
- **Vibratory torque** per speed and order, on the same node and in the same sense.  A rigid gear is a
  constraint the twin eliminates, so its torque is the constraint's: the far side's dynamic residual
  ``Σ_far (u_n / u_g) (Z(ω) X − F)_n`` (``Z = K(1 + i·loss) − ω² M + i ω C``, the full coordinates'): each
  node's constraint torques, summed with the weights of the rigid motion, leave only the cut gear's (every
  other rigid gear on the far side does no work in rigid motion, so its two reactions cancel).  An elastic
  mesh's is its tooth force on the far wheel, ``−r_b (k + i ω c) δ``, ``δ`` the mesh's deflection along the
  line of action.

A gear in a loop (two paths between its wheels) is not a bridge and is left out with a note.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vproto.lumped.excitation import mean_torques
from vproto.lumped.twin import LumpedTwin, mesh_gradients
from vproto.model.machine import Machine
from vproto.model.rigid_motion import links
from vproto.units import rpm_to_rad_s

__all__ = ["GearLoads", "gear_loads", "far_side"]


@dataclass(frozen=True, eq=False)
class GearLoads:
    """Per gear (``names``; each on its far-side node ``nodes``): ``mean`` (n_rpm, n_gears) [N m] and
    ``vibratory`` (n_rpm, n_orders, n_gears) complex [N m]; ``notes``: the gears left out and why."""

    names: tuple[str, ...]
    nodes: tuple[str, ...]
    mean: np.ndarray
    vibratory: np.ndarray
    notes: tuple[str, ...] = ()


def far_side(machine: Machine, link: object) -> set[str] | None:
    """The nodes that removing ``link`` (a gear or mesh record) cuts off from the first node; ``None`` when it
    is not a bridge (its two wheels still joined another way) or the first node reaches neither wheel."""
    near: dict[str, set[str]] = {n: set() for n in machine.node_names}
    edges = [(a, b) for a, b, _, el in links(machine) if el is not link]
    for el in machine.elements:  # an element joining several nodes joins them all
        ends = [n for _, n in el.nodes() if n in near]
        edges += list(zip(ends[:-1], ends[1:]))
    for a, b in edges:
        if a in near and b in near:
            near[a].add(b)
            near[b].add(a)
    first = machine.node_names[0]
    seen, stack = {first}, [first]
    while stack:
        for v in near[stack.pop()]:
            if v not in seen:
                seen.add(v)
                stack.append(v)
    a, b = link.between
    if (a in seen) == (b in seen):
        return None
    return set(machine.node_names) - seen


def gear_loads(machine: Machine, twins: list[LumpedTwin], rpm: np.ndarray, orders: tuple[float, ...],
               X: np.ndarray, F: np.ndarray) -> GearLoads:
    """The gears' torques over a sweep.  ``twins``: the twin at each speed (one twin: at every speed);
    ``X`` (n_rpm, n_orders, n) the response and ``F`` the loads on the twin's full coordinates."""
    rpm = np.asarray(rpm, float)
    twin = twins[0]
    coords = twin.node_names
    index = {c: i for i, c in enumerate(coords)}
    u = twin.rigid_motion  # on every coordinate: a node's speed factor, 0 for a bearing's translation
    names, nodes, cuts, notes = [], [], [], []
    for g in (*machine.gears, *machine.meshes):
        far = far_side(machine, g)
        if far is None:
            notes.append(f"{g.name}: not checked for hammer (its wheels are joined another way too, so the "
                         "torque it carries is not fixed by a cut of the train)")
            continue
        node = g.between[1] if g.between[1] in far else g.between[0]
        if u[index[node]] == 0.0:
            notes.append(f"{g.name}: not checked for hammer (its far side is held at rest: a locked brake)")
            continue
        names.append(g.name)
        nodes.append(node)
        cuts.append((g, far))
    n_rpm, n_ord = X.shape[:2]
    mean = np.zeros((n_rpm, len(cuts)))
    vib = np.zeros((n_rpm, n_ord, len(cuts)), complex)
    if not cuts:
        return GearLoads((), (), mean, vib, tuple(notes))
    w = rpm_to_rad_s(rpm)[:, None] * np.asarray(orders, float)[None, :]
    n_nodes = len(machine.node_names)
    beyond = set().union(*(far for _, far in cuts))  # only the far sides' torques are needed
    means = np.stack([mean_torques(machine, float(r), beyond) for r in rpm])  # (n_rpm, n_nodes)
    grads = dict(zip((id(m) for m in machine.meshes), mesh_gradients(machine, index)))
    # the node each coordinate beyond the nodes moves with (a bearing's translation does not turn: u = 0)
    follows = {c.name: c.follows for c in machine.element_coordinates}
    for j, ((g, far), node) in enumerate(zip(cuts, nodes)):
        # the rigid motion's weights on the far side's coordinates, referred to the gear's far node
        row = np.array([u[i] / u[index[node]] if (c if i < n_nodes else follows.get(c)) in far else 0.0
                        for i, c in enumerate(coords)])
        mean[:, j] = -means @ row[:n_nodes]
        if id(g) in grads:  # an elastic mesh: its tooth force on the far wheel
            r_far = g.pitch_radius[list(g.between).index(node)]
            vib[:, :, j] = -r_far * (g.stiffness + 1j * w * g.damping) * (X @ grads[id(g)])
            continue
        if len(twins) == 1:  # the same twin at every speed
            vib[:, :, j] = _residual(twin, row, X, F, w)
        else:
            for i, t in enumerate(twins):
                vib[i, :, j] = _residual(t, row, X[i], F[i], w[i])
    return GearLoads(tuple(names), tuple(nodes), mean, vib, tuple(notes))


def _residual(twin: LumpedTwin, row: np.ndarray, X: np.ndarray, F: np.ndarray, w: np.ndarray) -> np.ndarray:
    """``row · (Z(ω) X − F)`` for responses ``X`` (..., n) and loads ``F`` at frequencies ``w`` (...)."""
    rK = row @ (twin.K + 1j * twin.loss_matrix)
    out = X @ rK - w**2 * (X @ (row @ twin.M)) + 1j * w * (X @ (row @ twin.C_no_rubber)) - F @ row
    if twin.junctions is not None:  # the traction contacts' Maxwell stiffness, at each frequency
        w = np.broadcast_to(w, out.shape)
        flat_x, flat_w = X.reshape(-1, X.shape[-1]), w.reshape(-1)
        extra = np.array([x @ (row @ twin.junctions.stiffness(1j * wi)) for x, wi in zip(flat_x, flat_w)])
        out = out + extra.reshape(out.shape)
    return out
