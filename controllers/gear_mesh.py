"""Elastic gear mesh with backlash: the tooth force along the line of action.

``mesh_force(delta, delta_dot, k, c, b)``: ``delta`` [m] is the relative displacement of the two
pitch points along the line of action (the caller adds the pitch error), positive when the teeth
are pressed together; ``delta_dot`` its rate.  Inside the dead band ``|δ| ≤ b/2`` the force is 0;
outside, the spring force is ``f_c = k (δ ∓ b/2)`` and the oil damping ``f_d = c δ̇`` is added by
the rule of Modelica's ``Rotational.Components.ElastoBacklash``: the damping force is limited to
the spring force's magnitude, and the total force never changes sign against the spring force
(the teeth are never pulled together):

    δ >  b/2:  F = 0 if f_c + f_d ≤ 0 else f_c + min(f_c, f_d)
    δ < −b/2:  F = 0 if f_c + f_d ≥ 0 else f_c + max(f_c, f_d)

``F`` is continuous in δ (0 at both edges, ``|F| ≤ 2 |f_c|``) and odd in (δ, δ̇).  The force acts
on side ``a`` as ``−F ∂δ/∂q_a`` and on side ``b`` as ``−F ∂δ/∂q_b`` (for ``δ = r_a θ_a + r_b θ_b +
y_a + y_b``: torques ``−F r_a``, ``−F r_b``, bearing forces ``−F``).
"""

from __future__ import annotations

from vproto.controllers._jit import njit

__all__ = ["mesh_force", "mesh_potential"]


@njit
def mesh_force(delta, delta_dot, stiffness, damping, backlash):
    """Tooth force [N] along the line of action (positive: pushing the flanks apart, δ > b/2)."""
    h = 0.5 * backlash
    if delta > h:
        fc = stiffness * (delta - h)
        fd = damping * delta_dot
        if fc + fd <= 0.0:
            return 0.0
        return fc + min(fc, fd)
    if delta < -h:
        fc = stiffness * (delta + h)
        fd = damping * delta_dot
        if fc + fd >= 0.0:
            return 0.0
        return fc + max(fc, fd)
    return 0.0


@njit
def mesh_potential(delta, stiffness, backlash):
    """Elastic energy [J] of the teeth: ``k (|δ| − b/2)² / 2`` outside the dead band, else 0."""
    e = abs(delta) - 0.5 * backlash
    return 0.5 * stiffness * e * e if e > 0.0 else 0.0
