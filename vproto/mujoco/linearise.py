"""Modal analysis of the compiled MuJoCo model of a machine.

The model is linearised at rest in a configuration where the whole train is
turned rigidly to a crank angle θ (every slider-crank loop closed exactly):

* ``M`` is MuJoCo's joint-space inertia (``mj_fullM``);
* ``K = −∂qfrc_passive/∂qpos`` and ``C = −∂qfrc_passive/∂qvel`` by central
  finite differences (every passive element of the model is linear, so these
  are exact to rounding);
* the equality constraints (gears, slider-crank loops) are eliminated on the
  null space ``N`` of their Jacobian (the ``efc_J`` rows of type equality):
  at rest and without preload the constraint forces vanish, so
  ``Nᵀ M N``, ``Nᵀ K N``, ``Nᵀ C N`` are the exact linearisation of the
  constrained system — the constraints' ``solref``/``solimp`` softness does
  not enter.

"Turned rigidly to θ" means: the first node of each geared group at θ, geared
nodes at ratio·θ (:meth:`~vproto.mujoco.build.MujocoBuild.rigid_node_angles`);
each cylinder sees its own throw's angle.  The lumped twin evaluates every
cylinder at θ, which is the same whenever the throws are not behind a gear.

The null-space basis is changed so that the reduced coordinates are the
absolute angles of the independent nodes of :func:`vproto.lumped.twin.gear_transform`;
the reduced matrices are then directly comparable with the lumped twin's
``Jr``, ``Kr``, ``Cr`` and the shapes map onto node names through the same
transform ``T``.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
import scipy.linalg

from vproto.errors import BuildError, UsageError
from vproto.lumped.twin import gear_transform
from vproto.model.machine import Machine
from vproto.lumped.modes import ModalResult, modal_analysis
from vproto.mujoco.build import MujocoBuild, build_spec

__all__ = ["Linearization", "linearize", "linearize_build", "mujoco_modes", "CYCLE_ANGLES"]

CYCLE_ANGLES = 36  # crank angles averaged for the cycle-mean inertia
_FD_STEP = 1e-6  # [rad] or [m]; exact for the linear passive elements, any step works


@dataclass(frozen=True)
class Linearization:
    """Reduced linear model ``M ÿ + C ẏ + K y = 0`` of a MuJoCo build at one crank angle.

    ``y`` are the absolute angles [rad] of ``coordinates`` (the independent
    nodes); node angles are ``θ = transform @ y`` in ``node_names`` order;
    the joint velocities are ``qvel = basis @ ẏ``.
    """

    M: np.ndarray  # [kg m^2]
    K: np.ndarray  # [N m/rad]
    C: np.ndarray  # [N m s/rad]
    transform: np.ndarray
    basis: np.ndarray  # (nv, n_coordinates)
    coordinates: tuple[str, ...]
    node_names: tuple[str, ...]
    crank_angle: float  # [rad]
    constraint_violation: float  # max |efc_pos| of the equality rows at the configuration [rad or m]


def _dense_copy(model: mujoco.MjModel) -> mujoco.MjModel:
    m = model.__copy__()
    m.opt.jacobian = mujoco.mjtJacobian.mjJAC_DENSE
    return m


def _passive_jacobians(model: mujoco.MjModel, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
    """K = −∂qfrc_passive/∂qpos, C = −∂qfrc_passive/∂qvel by central differences (hinge/slide joints only)."""
    nv = model.nv
    q0, v0 = data.qpos.copy(), data.qvel.copy()
    K = np.zeros((nv, nv))
    C = np.zeros((nv, nv))
    dq = np.zeros(nv)
    for j in range(nv):
        for sign in (1.0, -1.0):
            dq[:] = 0.0
            dq[j] = sign * _FD_STEP
            data.qpos[:] = q0
            mujoco.mj_integratePos(model, data.qpos, dq, 1.0)
            data.qvel[:] = v0
            mujoco.mj_forward(model, data)
            K[:, j] -= sign * data.qfrc_passive / (2.0 * _FD_STEP)
            data.qpos[:] = q0
            data.qvel[:] = v0
            data.qvel[j] += sign * _FD_STEP
            mujoco.mj_forward(model, data)
            C[:, j] -= sign * data.qfrc_passive / (2.0 * _FD_STEP)
    data.qpos[:], data.qvel[:] = q0, v0
    mujoco.mj_forward(model, data)
    return K, C


def linearize_build(build: MujocoBuild, model: mujoco.MjModel | None = None, *,
                    crank_angle: float = 0.0) -> Linearization:
    """Linearise a build at rest, turned rigidly to ``crank_angle`` [rad] (see the module docstring)."""
    if model is None:
        model = build.compile()
    allowed = {int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)}
    if any(int(t) not in allowed for t in model.jnt_type):
        raise BuildError(f"machine {build.machine.name!r}: linearisation supports hinge and slide joints only")
    m = _dense_copy(model)
    d = mujoco.MjData(m)
    d.qpos[:] = build.qpos(m, build.rigid_node_angles(crank_angle))
    d.qvel[:] = 0.0
    mujoco.mj_forward(m, d)
    nv = m.nv
    rows = np.flatnonzero(d.efc_type[: d.nefc] == int(mujoco.mjtConstraint.mjCNSTR_EQUALITY))
    violation = float(np.max(np.abs(d.efc_pos[rows]))) if len(rows) else 0.0
    Jeq = d.efc_J[: d.nefc * nv].reshape(d.nefc, nv)[rows] if len(rows) else np.zeros((0, nv))
    N = scipy.linalg.null_space(Jeq) if len(rows) else np.eye(nv)

    T, coords = gear_transform(build.machine)
    B = build.node_map(m) @ N  # node angles from null-space coordinates
    if N.shape[1] != T.shape[1]:
        raise BuildError(f"machine {build.machine.name!r}: the MuJoCo model has {N.shape[1]} independent "
                         f"coordinates, the gear reduction {T.shape[1]}; are the gear ratios consistent?")
    G, *_ = np.linalg.lstsq(B, T, rcond=None)
    if not np.allclose(B @ G, T, rtol=0.0, atol=1e-9 * max(1.0, float(np.max(np.abs(T))))):
        raise BuildError(f"machine {build.machine.name!r}: the constraint null space does not map onto the "
                         "independent node angles (inconsistent gear loop?)")
    basis = N @ G

    Mfull = np.zeros((nv, nv))
    mujoco.mj_fullM(m, d, Mfull)
    Kfull, Cfull = _passive_jacobians(m, d)

    def reduce(X: np.ndarray) -> np.ndarray:
        R = basis.T @ X @ basis
        return 0.5 * (R + R.T)

    return Linearization(M=reduce(Mfull), K=reduce(Kfull), C=reduce(Cfull), transform=T, basis=basis,
                         coordinates=coords, node_names=build.machine.node_names,
                         crank_angle=float(crank_angle), constraint_violation=violation)


def linearize(machine: Machine, *, crank_angle: float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Reduced ``(M, K, C)`` of the MuJoCo model of ``machine`` frozen at ``crank_angle`` [rad].

    The coordinates are the absolute angles of the independent nodes of
    :func:`vproto.lumped.twin.gear_transform` (same order as the lumped twin's
    ``Jr``, ``Kr``, ``Cr``).
    """
    lin = linearize_build(build_spec(machine), crank_angle=crank_angle)
    return lin.M, lin.K, lin.C


def mujoco_modes(machine: Machine, *, crank_angle: float | None = None,
                 n_angles: int = CYCLE_ANGLES) -> ModalResult:
    """Modes of the MuJoCo model of ``machine``.

    ``crank_angle=None``: the reduced inertia averaged over ``n_angles``
    crank angles uniformly spaced over one revolution (equals the lumped twin
    with ``cylinder_inertia="cycle_mean"``; the average of the smooth periodic
    ``(dx/dθ)²`` is exact to rounding with 36 points).  A number [rad]: the
    train frozen at that crank angle (equals ``cylinder_inertia=<angle>``).
    """
    if crank_angle is None and int(n_angles) < 1:
        raise UsageError(f"n_angles: expected a positive number of crank angles, got {n_angles!r}")
    build = build_spec(machine)
    model = build.compile()
    if crank_angle is not None:
        lin = linearize_build(build, model, crank_angle=crank_angle)
        M = lin.M
    else:
        if not machine.cylinders:
            n_angles = 1  # nothing depends on the crank angle
        lins = [linearize_build(build, model, crank_angle=2.0 * np.pi * k / n_angles) for k in range(n_angles)]
        lin = lins[0]
        M = np.mean([x.M for x in lins], axis=0)
    from vproto.model.rigid_motion import rigid_body_mode_count

    return modal_analysis(M, lin.K, lin.C, lin.transform, lin.node_names, engine="mujoco",
                          machine_name=machine.name, rigid_modes=rigid_body_mode_count(machine))
