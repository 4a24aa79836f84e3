"""The induction motor of a machine description (``[motor]`` in the model file).

Either nameplate data (fitted to an equivalent circuit by
:meth:`vproto.controllers.induction_motor.InductionMotorParams.from_nameplate`)
or the circuit itself.  ``model = "dq"`` (default) integrates the stator and
rotor flux linkages with the mechanism (switching transients); ``"kloss"``
uses the steady torque–slip curve.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import Optional

from vproto.errors import ModelError

__all__ = ["MotorSpec", "NAMEPLATE", "CIRCUIT"]

NAMEPLATE = ("rated_power", "rated_speed", "poles", "frequency", "voltage", "breakdown_torque_ratio",
             "locked_rotor_torque_ratio", "starting_current_ratio")
CIRCUIT = ("stator_resistance", "rotor_resistance", "stator_leakage_inductance", "rotor_leakage_inductance",
           "magnetizing_inductance")


@dataclass(frozen=True, kw_only=True, eq=False)
class MotorSpec:
    """Motor on node ``at``; SI (rated_speed in rad/s, frequency in Hz, voltage RMS line-to-line)."""

    at: str
    stator: Optional[str] = None  # node carrying the stator reaction (a mounted frame); None: the ground
    model: str = "dq"
    poles: int = 4
    frequency: float = 50.0
    voltage: float = 400.0
    rated_power: Optional[float] = None
    rated_speed: Optional[float] = None
    breakdown_torque_ratio: Optional[float] = None
    locked_rotor_torque_ratio: Optional[float] = None
    starting_current_ratio: Optional[float] = None
    efficiency: Optional[float] = None
    power_factor: Optional[float] = None
    rotor: str = "double"
    circuit: Optional[dict] = field(default=None)  # Rs, Rr, Lls, Llr, Lm [ohm, H]
    source: Optional[str] = None

    def __post_init__(self) -> None:
        el = f"[motor] at '{self.at}'"

        def need(fld, ok, allowed, given):
            if not ok:
                raise ModelError(file=self.source, element=el, field=fld, allowed=allowed, given=given)

        need("model", self.model in ("dq", "kloss"), "'dq' or 'kloss'", self.model)
        need("poles", isinstance(self.poles, int) and self.poles >= 2 and self.poles % 2 == 0,
             "an even number of poles >= 2", self.poles)
        need("frequency", self.frequency > 0, "a positive line frequency [Hz]", self.frequency)
        need("voltage", self.voltage > 0, "a positive line voltage [V]", self.voltage)
        need("rotor", self.rotor in ("single", "double"), "'single' or 'double' cage", self.rotor)
        if self.circuit is None:
            for f in NAMEPLATE:
                if f in ("poles", "frequency", "voltage"):
                    continue
                v = getattr(self, f)
                need(f, v is not None, f"a value (nameplate data need {', '.join(NAMEPLATE)}, "
                                       f"or give the circuit: {', '.join(CIRCUIT)})", "<missing>")
                need(f, v > 0, "a positive value", v)
        else:
            for f in CIRCUIT:
                v = self.circuit.get(f)
                need(f, isinstance(v, (int, float)) and not isinstance(v, bool) and v > 0 and v < float("inf"),
                     "a positive circuit value (resistance [ohm], inductance [H])", v)

    @cached_property
    def params(self):
        """The fitted (or given) :class:`InductionMotorParams`; errors name the [motor] table."""
        from vproto.controllers.induction_motor import InductionMotorParams

        if self.circuit is not None:
            c = self.circuit
            return InductionMotorParams(Rs=c["stator_resistance"], Rr=c["rotor_resistance"],
                                        Lls=c["stator_leakage_inductance"], Llr=c["rotor_leakage_inductance"],
                                        Lm=c["magnetizing_inductance"], poles=self.poles,
                                        frequency=self.frequency, voltage=self.voltage)
        try:
            return InductionMotorParams.from_nameplate(
                self.rated_power, self.rated_speed * 30.0 / 3.141592653589793, self.poles, self.frequency,
                self.voltage, self.breakdown_torque_ratio, self.locked_rotor_torque_ratio,
                self.starting_current_ratio, efficiency=self.efficiency, power_factor=self.power_factor,
                rotor=self.rotor)
        except ValueError as exc:
            raise ModelError(file=self.source, element=f"[motor] at '{self.at}'", field=None,
                             allowed="nameplate data an equivalent circuit can meet", given=f"<{exc}>") from None
