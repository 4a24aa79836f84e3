"""The element protocol: what a kind of element declares, once, for every layer.

A kind is one module of :mod:`vproto.model.kinds` holding one frozen dataclass that derives from
:class:`Element`.  The class declares

- its **fields**, with :func:`vproto.model.fields.spec` (units, ranges, documentation: the loader reads
  them, ``__post_init__`` checks them, the reference's field table is generated from them);
- its **table**, the model file's ``[[table]]`` name (:data:`Element.table`);
- its **topology**: the nodes it joins (:meth:`Element.nodes`), the nodes it holds to ground in rigid
  motion (:meth:`Element.grounded`) and the coordinates it adds to the lumped twin
  (:meth:`Element.coordinates`: each follows a node in rigid motion with a factor, with its own inertia);
- its **lumped contribution**: mean inertia on nodes (:meth:`Element.inertias`), and stiffness, damping
  and loss (:meth:`Element.lumped`), linearised about the mean speed the context gives (a kind whose
  contribution depends on it sets :data:`Element.speed_dependent`; the twin is then built per speed);
- its **harmonic load**, the sweep's (:meth:`Element.orders`, :meth:`Element.harmonic_torques`), and its
  mean torques at the mean speed (:meth:`Element.mean_torques`);
- its **MjSpec contribution** (:meth:`Element.mjspec`): bodies, joints, tendons and visuals on the
  bodies the build made for the nodes, and the joint combination that reads each coordinate it adds;
  why the model linearised at rest lacks its modes, if it does (:data:`Element.not_at_rest`);
- its **time-domain hooks**: the kernel controllers it needs (:meth:`Element.controllers`), damping the
  kernel measures against the mean-speed reference (:meth:`Element.reference_damping`), the frequencies
  the step is held against (:meth:`Element.time_domain_frequencies`), the joint values of a state given
  the node angles (:meth:`Element.qpos`, :meth:`Element.qvel`) and its probes (:meth:`Element.probes`);
- where a linear response leaves its linear range (:meth:`Element.check_response`: the sweep's warnings),
  and its checks of a sweep against a rule (:meth:`Element.verdicts`: ``summary.json``'s ``checks``).

Each hook receives a context object from the layer that calls it (the lumped twin, the MuJoCo build,
the runtime), so a kind imports nothing above the model layer; the layers loop over
``Machine.elements`` and call the hooks, with no branch on the kind.  The contexts' methods are
listed on the hooks below.  A kind whose hooks need no more than these contexts is added by its
module alone: the registry (:mod:`vproto.model.kinds`) finds it, the loader maps its table to it,
and the twin, the build and the runtime take it as they are.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar, Mapping

from vproto.model.fields import check

__all__ = ["Element", "Coordinate"]


@dataclass(frozen=True)
class Coordinate:
    """A coordinate an element adds to the lumped twin (after the nodes).

    ``follows``: the node it moves with in rigid motion, ``factor`` times that node's angle (1 for an
    angle that turns with it, 0 for a translation held by a spring to ground); ``unit``: ``"rad"`` or
    ``"m"``; ``inertia``: its own inertia [kg m²] (mass [kg] for a translation), on the twin's diagonal and
    in the rigid train's inertia; ``what``: a line for tables and probes.
    """

    name: str
    follows: str
    inertia: float
    factor: float = 1.0
    unit: str = "rad"
    what: str = ""


class Element:
    """Base of the element kinds of :mod:`vproto.model.kinds` (see the module docstring).

    Subclasses are frozen, keyword-only dataclasses with a ``name`` field.  Every hook has a default
    that contributes nothing, so a kind defines only the hooks it needs.
    """

    #: the model file's table: ``[[table]]``
    table: ClassVar[str] = ""
    #: one line for the README's list of kinds
    summary: ClassVar[str] = ""
    #: the page of the model-file reference its table is on (:data:`vproto.model.field_tables.FAMILIES`)
    family: ClassVar[str] = ""
    #: the lumped contribution depends on the mean speed (the twin is linearised per speed)
    speed_dependent: ClassVar[bool] = False
    #: why the MuJoCo model linearised at rest has not this element's modes ("" when it has): the MuJoCo
    #: modes (``--engine mujoco``, the report's) are then refused with it, and left out of the report
    not_at_rest: ClassVar[str] = ""

    name: str

    def __post_init__(self) -> None:
        """The default name where none is given, then every field's range, then :meth:`validate`."""
        if not self.name:
            object.__setattr__(self, "name", self.default_name())
        check(self, self.label)
        self.validate()

    def default_name(self) -> str:
        """The name of an element given none: ``<at>_<table>``."""
        return f"{self.at}_{self.table}"

    def validate(self) -> None:
        """Relations between fields (each field's own range is its declaration's, checked before)."""

    def file_checks(self) -> None:
        """What a model file may not give although the Python API may (the loader calls it after
        :meth:`validate`): a value that is a slip in a file but a deliberate case of a study or a test (a
        valve whose lash eats its lift, a deactivated valve).  Raises :class:`~vproto.errors.ModelError`."""

    @property
    def label(self) -> str:
        """How errors and the MJCF name it: ``[[table]] 'name'``."""
        return f"[[{self.table}]] '{self.name}'"

    def nodes(self) -> tuple[tuple[str, str], ...]:
        """``(field, node)`` for every node it joins (the machine checks each exists)."""
        return ()

    def shafts(self) -> tuple[tuple[str, str], ...]:
        """``(field, shaft)`` for every ``[[shaft]]`` it refers to (the machine checks each exists)."""
        return ()

    def grounded(self) -> tuple[str, ...]:
        """Nodes it holds at rest in rigid motion (a spring to ground): their group does not turn."""
        return ()

    def reference_damping(self) -> tuple[tuple[str, float], ...]:
        """``(node, c)``: damping it puts on a node's absolute speed in MuJoCo (``build.ground``) that the
        time domain measures against the mean-speed reference (the kernel adds ``c f Ω_ref``)."""
        return ()

    def inertias(self) -> tuple[tuple[str, float], ...]:
        """``(node, J)``: mean inertia [kg m²] it adds to a node (a valve train's ``m mean(h'²)``), in the
        twin's diagonal and the rigid train's inertia alike."""
        return ()

    def coordinates(self) -> tuple[Coordinate, ...]:
        """The coordinates it adds to the lumped twin, after the nodes and bearing translations."""
        return ()

    def lumped(self, twin: Any) -> None:
        """Add the linear contribution through ``twin`` (:class:`vproto.lumped.twin.Assembly`):
        ``twin.inertia(coordinate, J)`` (beyond the coordinates' own and :meth:`inertias`), ``twin.spring(a, b, k)`` (``b`` may be ``None``: to ground),
        ``twin.damper(a, b, c)``, ``twin.loss(a, b, k_loss)`` (hysteretic part in the frequency domain)
        and ``twin.mean_speed(node)`` [rad/s], the mean speed it is linearised about."""

    def mjspec(self, build: Any) -> None:
        """Add bodies, joints and visuals through ``build`` (:class:`vproto.mujoco.build.ElementBuild`):
        ``build.spec``, ``build.mj`` (the ``mujoco`` module), ``build.body(node)`` (the node's
        ``MjsBody``), ``build.size(node)`` (its disc's radius and thickness [m]), ``build.visual`` (the
        visual default, ``None`` without visuals), ``build.solref`` and ``build.solimp`` (a loop closure's
        constraint settings), ``build.absolute(node)`` (the joints whose sum is the node's absolute angle,
        ``{joint: 1.0}``), ``build.ground(node, stiffness=, damping=, info=)`` (a
        spring and damper on the node's absolute angle) and ``build.coordinate(name, {joint: coefficient},
        node)``: a coordinate of :meth:`coordinates` as ``node``'s absolute angle plus a combination of
        joints (every coordinate it adds must be given)."""

    def check_response(self, response: Any, drive: Any, orders: Any) -> list:
        """Where a linear response leaves the range this element's linearisation holds:
        :class:`vproto.model.plausibility.Implausible` records (warnings; errors with ``--strict``).
        ``response(coordinate)`` is a coordinate's complex amplitude [rad or m] per speed and order
        (``(len(drive.rpm), len(orders))``); ``drive`` (:class:`vproto.lumped.excitation.Drive`) gives the
        first node's speeds ``drive.rpm`` [rev/min] and each node's ``drive.speed(node)`` [rad/s]."""
        return []

    def verdicts(self, result: Any, machine: Any) -> dict:
        """A check of a sweep (:class:`vproto.results.sweep.SweepResult` of ``machine``) against a rule or an
        allowable, for ``summary.json`` (``vproto run``): a JSON-able dict with a ``"verdict"``; ``{}``: none."""
        return {}

    def time_domain_frequencies(self) -> tuple[tuple[float, str], ...]:
        """``(frequency [Hz], what)``: the natural frequencies its time-domain model adds that the lumped twin
        does not have (a contact's); the runtime holds the time step against them as it does the twin's."""
        return ()

    def orders(self, drive: Any) -> tuple[float, ...]:
        """The orders (per revolution of the first node) at which it puts harmonic torques on the train, up
        to ``drive.max_order`` where it has more (``drive``: :class:`vproto.lumped.excitation.Drive`)."""
        return ()

    def harmonic_torques(self, order: float, drive: Any) -> tuple[tuple[str, Any], ...]:
        """``(node, amplitude)``: its harmonic torque at ``order``, a complex amplitude [N m] of
        ``Re(T e^{i order θ})`` (θ the first node's angle): a number, or an array over ``drive.rpm``
        [rev/min of the first node]; ``drive.factor(node)`` is a node's rigid-motion speed factor and
        ``drive.speed(node)`` its mean speed [rad/s] at each of those speeds."""
        return ()

    def mean_torques(self, speed: Any) -> tuple[tuple[str, float], ...]:
        """``(node, torque)``: the cycle-mean torques [N m] it applies at the nodes' mean speeds
        (``speed(node)`` [rad/s]): what loads the train's static twist at the start of a run."""
        return ()

    def controllers(self) -> tuple[tuple[str, dict], ...]:
        """``(kernel kind, fields)``: the time-domain kernel's controllers it needs, by the ``NAME`` of
        their module in :mod:`vproto.sim.elements` (a force law MuJoCo does not model: a load torque)."""
        return ()

    def qpos(self, values: Mapping[str, float]) -> dict[str, float]:
        """Joint positions for a state with the given coordinate values (nodes and this element's
        coordinates, by name; a coordinate missing from ``values`` is at rest on its node)."""
        return {}

    def qvel(self, values: Mapping[str, float], speeds: Mapping[str, float]) -> dict[str, float]:
        """Joint speeds for a state with the given coordinate speeds (as :meth:`qpos`)."""
        return {}

    def activations(self, values: Mapping[str, float], speeds: Mapping[str, float]) -> dict[str, float]:
        """Initial activations of the kernel states it adds (actuators of user dynamics, by name) for a state
        with the given coordinate values and speeds (as :meth:`qpos`): an air cylinder's gas at ambient."""
        return {}

    def loops(self) -> tuple[str, ...]:
        """Names of the loop-closing equalities it adds in MuJoCo (a slider crank's ``connect``): the run's
        health check holds their residual under ``SimConfig.max_residual``."""
        return ()

    def state_checks(self, model: Any) -> tuple:
        """``f(data, where)`` raising a :class:`~vproto.errors.SimulationError` (with the cause and a remedy)
        where the run's state leaves what its model holds (a gas of negative mass), called by the run's
        health check; ``model`` the compiled ``MjModel``."""
        return ()

    def probes(self, run: Any) -> None:
        """Add time-domain outputs through ``run``: ``run.joint(name)`` (positions over the samples),
        ``run.joint_speed(name)``, ``run.coordinate(name)`` (a twin coordinate over the samples; a node's
        absolute angle), ``run.coordinate_speed(name)``, ``run.activation(actuator)`` (a kernel state),
        ``run.kernel_probe(field)`` (a field of the kernel's probe record at the samples) and
        ``run.add(element, quantity, unit, values)``."""
