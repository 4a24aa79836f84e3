"""A :class:`~vproto.model.machine.Machine` with its couplings and viscous dampers expanded into elements."""

from __future__ import annotations

from dataclasses import replace

from vproto.errors import ModelError
from vproto.model.machine import Machine, Shaft

__all__ = ["assemble_machine"]


def assemble_machine(*, couplings=(), viscous_dampers=(), **kwargs) -> Machine:
    """A :class:`Machine` from its keyword arguments plus coupling and viscous-damper records.

    ``kwargs`` are :class:`Machine` fields (``name``, ``inertias``, ``shafts``, ...).
    Each :class:`~vproto.model.machine.ViscousDamper` adds its ring inertia and its
    fluid shaft (:meth:`~vproto.model.machine.ViscousDamper.elements`); each
    :class:`~vproto.model.machine.Coupling` adds the shaft of the same name with its
    stiffness, allowable torque and the equivalent viscous damping
    ``c = ψ k / (2π ω_ref)``.  A coupling without ``reference_frequency`` is left
    unresolved, its shaft undamped: :func:`vproto.lumped.twin.resolved` damps it at
    the train's first flexible natural frequency (every consumer of the damping, the
    twin, the MuJoCo build and the runtime, resolves first; ``vproto.load`` returns the
    resolved machine).  Shaft order: the given shafts, the damper fluids, the couplings.
    """
    inertias = tuple(kwargs.pop("inertias", ()))
    shafts = tuple(kwargs.pop("shafts", ()))
    vds = tuple(viscous_dampers)
    expanded = tuple(kwargs.pop("_expanded_viscous_dampers", ()))  # records whose elements are already in
    used = {i.name for i in inertias} | {t.name for t in kwargs.get("tuned_dampers", ())}
    for v in vds:
        if v.name in used:
            raise ModelError(file=kwargs.get("source"), element=f"[[viscous_damper]] '{v.name}'", field="name",
                             allowed="a new node name for the ring (not already used by a node)", given=v.name)
        used.add(v.name)
        ring, fluid = v.elements()
        inertias += (ring,)
        shafts += (fluid,)
    common = dict(inertias=inertias, viscous_dampers=expanded + vds, **kwargs)
    if couplings:  # check with the records first, so that errors in a coupling name the [[coupling]]
        probe = tuple(replace(c, reference_frequency=1.0) for c in couplings)
        try:
            Machine(shafts=shafts + tuple(c.shaft() for c in probe), couplings=probe, **common)
        except ModelError as exc:
            if exc.element.startswith("[[coupling]]"):
                raise
    undamped = tuple(Shaft(name=c.name, between=tuple(c.between), stiffness=c.stiffness, damping=0.0,
                           allowable_torque=c.allowable_torque) for c in couplings)
    m0 = Machine(shafts=shafts + undamped, **common)
    if not couplings:
        return m0
    # a coupling without reference_frequency stays unresolved here (its shaft undamped): its default, the
    # train's first flexible mode, is the lumped twin's to compute (vproto.lumped.twin.resolved), a
    # layer above this one
    return replace(m0, shafts=m0.shafts[:-len(undamped)] + tuple(c.shaft() for c in couplings),
                   couplings=tuple(couplings))
