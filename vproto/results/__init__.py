"""Layer 4, results: labelled, time-first signals and analysis results, one protocol for all
(:class:`~vproto.results.base.Result`: ``to_dict``/``to_json``, ``save``/``load``, ``meta``,
``plot()`` handing off to :mod:`vproto.output`).

Importing this package imports only numpy and :mod:`vproto.errors`, :mod:`vproto.units`,
:mod:`vproto.io`; the producers (lumped twin, runtime, studies) import their result classes
from here.
"""

from vproto.results.air_engine import AirEngineResult, CycleIndicators
from vproto.results.base import Result, json_ready, load_result, read_header
from vproto.results.crank import Comparison, Misfire, RunUp
from vproto.results.cvt import CvtResult
from vproto.results.geared import GearedSetResult, SteadyRun
from vproto.results.modal import ModalResult, Mode
from vproto.results.orders import OrderResult
from vproto.results.param_study import ParamStudyResult
from vproto.results.parametric import ParametricModesResult
from vproto.results.scenario import ScenarioResult
from vproto.results.sim import SimResult, label
from vproto.results.study import StudyResult
from vproto.results.sweep import SweepResult, order_key

__all__ = ["Result", "load_result", "read_header", "json_ready", "SimResult", "label", "ModalResult", "Mode",
           "SweepResult", "order_key", "OrderResult", "ScenarioResult", "AirEngineResult", "CycleIndicators",
           "Comparison", "RunUp", "Misfire", "StudyResult", "ParametricModesResult", "ParamStudyResult",
           "GearedSetResult", "SteadyRun", "CvtResult"]
