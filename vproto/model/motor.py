"""The induction motor of a machine description (``[motor]`` in the model file).

Either nameplate data (fitted to an equivalent circuit by
:meth:`vproto.controllers.induction_motor.InductionMotorParams.from_nameplate`)
or the circuit itself.  ``model = "dq"`` (default) integrates the stator and
rotor flux linkages with the mechanism (switching transients); ``"kloss"``
uses the steady torque–slip curve.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property
from typing import Optional

import numpy as np

from vproto.errors import ModelError
from vproto.model.fields import Spec, check, check_value, spec

__all__ = ["MotorSpec", "NAMEPLATE", "CIRCUIT", "CIRCUIT_FIELDS"]

NAMEPLATE = ("rated_power", "rated_speed", "poles", "frequency", "voltage", "breakdown_torque_ratio",
             "locked_rotor_torque_ratio", "starting_current_ratio")
_CIRCUIT = "circuit value"
#: the equivalent circuit (``MotorSpec.circuit``; in the file, keys of [motor] beside the nameplate)
CIRCUIT_FIELDS = {
    "stator_resistance": Spec("resistance", 0.0, open_lo=True, what=_CIRCUIT, doc="Rs (the circuit: all five)"),
    "rotor_resistance": Spec("resistance", 0.0, open_lo=True, what=_CIRCUIT, doc="Rr"),
    "stator_leakage_inductance": Spec("inductance", 0.0, open_lo=True, what=_CIRCUIT, doc="Lls"),
    "rotor_leakage_inductance": Spec("inductance", 0.0, open_lo=True, what=_CIRCUIT, doc="Llr"),
    "magnetizing_inductance": Spec("inductance", 0.0, open_lo=True, what=_CIRCUIT, doc="Lm"),
}
CIRCUIT = tuple(CIRCUIT_FIELDS)
_NP = "nameplate (or give the circuit)"


@dataclass(frozen=True, kw_only=True, eq=False)
class MotorSpec:
    """Motor on node ``at``; SI (rated_speed in rad/s, frequency in Hz, voltage RMS line-to-line)."""

    at: str = spec("str", doc="the rotor's node")
    stator: Optional[str] = spec("str", None, doc="node carrying the stator reaction (a mounted frame); "
                                                  "default: the ground")
    model: str = spec("str", "dq", choices=("dq", "kloss"), doc="dq: flux linkages; kloss: steady torque-slip")
    poles: int = spec("int", 4, lo=2, required=True, doc="even")
    frequency: float = spec("frequency", 50.0, positive=True, what="line frequency", required=True)
    voltage: float = spec("voltage", 400.0, positive=True, what="line voltage", required=True,
                          doc="RMS line to line")
    # nameplate ranges of induction motors in practice, checked before the fit (IEC 60034-12, NEMA MG 1
    # designs A-D: breakdown 1.6-3.5, locked-rotor torque 0.5-3, starting current 4-9 times rated), widened
    rated_power: Optional[float] = spec("power", None, lo=1.0, doc=_NP)
    rated_speed: Optional[float] = spec("speed", None, positive=True, doc=_NP)
    breakdown_torque_ratio: Optional[float] = spec("ratio", None, lo=1.0, hi=10.0, open_lo=True,
                                                   doc=_NP + ", / rated torque (above 1: the motor carries its rating)")
    locked_rotor_torque_ratio: Optional[float] = spec("ratio", None, lo=0.05, hi=10.0, doc=_NP + ", / rated torque")
    starting_current_ratio: Optional[float] = spec("ratio", None, lo=1.0, hi=20.0, open_lo=True,
                                                   doc=_NP + ", / rated current")
    efficiency: Optional[float] = spec("ratio", None, positive=True, hi=1.0, doc="optional nameplate data")
    power_factor: Optional[float] = spec("ratio", None, positive=True, hi=1.0, doc="optional nameplate data")
    rotor: str = spec("str", "double", choices=("single", "double"), what="cage", doc="cage of the fit")
    linearised: bool = spec("bool", False, doc="the lumped twin takes the steady torque-speed slope at rated_speed: "
                                               "a damper -dT/dw (positive below breakdown) to the stator")
    circuit: Optional[dict] = field(default=None)  # CIRCUIT_FIELDS -> value [ohm, H]
    source: Optional[str] = None

    def __post_init__(self) -> None:
        el = f"[motor] at '{self.at}'"

        def need(fld, ok, allowed, given):
            if not ok:
                raise ModelError(file=self.source, element=el, field=fld, allowed=allowed, given=given)

        try:
            check(self, el)
            need("poles", self.poles % 2 == 0, "an even number of poles >= 2", self.poles)
            for f, s in CIRCUIT_FIELDS.items() if self.circuit is not None else ():
                check_value(s, f, self.circuit.get(f), el)
        except ModelError as exc:
            raise ModelError(file=self.source, element=el, field=exc.field, allowed=exc.allowed,
                             given=exc.given) from None
        if self.circuit is None:
            for f in NAMEPLATE:
                need(f, getattr(self, f) is not None, f"a value (nameplate data need {', '.join(NAMEPLATE)}, "
                                                      f"or give the circuit: {', '.join(CIRCUIT)})", "<missing>")

    def lumped(self, twin) -> None:
        """With :attr:`linearised`, the slip curve's slope at the rated speed: a damper from the rotor to the
        stator (the ground without one)."""
        if self.linearised:
            twin.damper(self.at, self.stator, self.damping())

    def damping(self, speed: float | None = None) -> float:
        """``−∂T/∂ω`` [N m s/rad] of the steady torque–speed curve of the equivalent circuit at ``speed``
        [rad/s] (default ``rated_speed``): positive between no load and breakdown, negative beyond.  The
        twin's electrical damping when :attr:`linearised`; it holds for vibration well below the rotor's
        slip frequency (the flux linkages' own dynamics, :mod:`vproto.controllers.induction_motor`, are
        not in it)."""
        from vproto.controllers.induction_motor import steady_torque

        w = self.rated_speed if speed is None else speed
        if w is None:
            raise ModelError(file=self.source, element=f"[motor] at '{self.at}'", field="rated_speed",
                             allowed="a rated speed (the linearised motor's operating point)", given=None)
        p = self.params
        ws = p.synchronous_speed
        s0, h = 1.0 - w / ws, 1e-6
        dT_ds = float(steady_torque(p, s0 + h) - steady_torque(p, s0 - h)) / (2.0 * h)
        return dT_ds / ws  # ω = ω_s (1 − s): −∂T/∂ω = (∂T/∂s) / ω_s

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
        import warnings

        try:
            with warnings.catch_warnings(), np.errstate(all="ignore"):  # a failed fit is said below, once
                warnings.simplefilter("ignore", RuntimeWarning)
                return InductionMotorParams.from_nameplate(
                    self.rated_power, self.rated_speed * 30.0 / 3.141592653589793, self.poles, self.frequency,
                    self.voltage, self.breakdown_torque_ratio, self.locked_rotor_torque_ratio,
                    self.starting_current_ratio, efficiency=self.efficiency, power_factor=self.power_factor,
                    rotor=self.rotor)
        except (ValueError, ArithmeticError, np.linalg.LinAlgError):
            given = (f"<{self.rated_power:.4g} W at {self.rated_speed * 30.0 / math.pi:.5g} rev/min, breakdown "
                     f"{self.breakdown_torque_ratio:g}, locked-rotor torque {self.locked_rotor_torque_ratio:g}, "
                     f"starting current {self.starting_current_ratio:g} x rated: no {self.rotor}-cage circuit "
                     "meets them all>")
            raise ModelError(file=self.source, element=f"[motor] at '{self.at}'", field=None,
                             allowed=("nameplate data an equivalent circuit can meet (try rotor = \"single\" or "
                                      "\"double\", check the ratios against the data sheet, or give the circuit: "
                                      f"{', '.join(CIRCUIT)})"), given=given) from None
