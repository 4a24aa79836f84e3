"""The co-simulation FMU (issue 27, item 5), fmpy running it in a process of its own (as a master would): ``vproto export-fmu`` writes an FMI 2.0 co-simulation FMU that
fmpy validates and simulates, sample for sample equal to ``vproto.simulate`` of the same run (the same
function stepped by the master: equal to rounding, held here to 1e-9), on the I4 with a parameter changed
and on a generated geared train with inputs on both sides of a reversing gear."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

import vproto
from vproto import cli
from vproto.errors import UsageError
from vproto.output.fmu import export_fmu, fmi_name
from vproto.sim.runtime import run_sampling, simulate

fmpy = pytest.importorskip("fmpy")  # the test extra has it; without it there is nothing to simulate an FMU with
pytest.importorskip("pythonfmu")
from fmpy import read_model_description  # noqa: E402
from fmpy.validation import validate_fmu  # noqa: E402

pytestmark = pytest.mark.mujoco

TRAIN = """
name = "geared_pair"
[analysis]
strokes = 2
sweep_rpm = [500, 2500, 100]
[[inertia]]
name = "motor"
inertia = 0.8
[[inertia]]
name = "hub"
inertia = 0.05
[[inertia]]
name = "pinion"
inertia = 0.02
[[inertia]]
name = "wheel"
inertia = 0.3
[[inertia]]
name = "load"
inertia = 2.0
[[shaft]]
name = "input"
between = ["motor", "hub"]
stiffness = "2e5 N*m/rad"
damping = 4.0
[[shaft]]
name = "quill"
between = ["hub", "pinion"]
stiffness = "8e4 N*m/rad"
damping = 2.0
[[gear]]
between = ["pinion", "wheel"]
ratio = -0.4
[[shaft]]
name = "output"
between = ["wheel", "load"]
stiffness = "5e5 N*m/rad"
damping = 10.0
[[excitation]]
at = "motor"
order = 1
amplitude = "40 N*m"
"""


def _fmu_run(path, stop, inputs: dict[str, float], start_values=None, step=None, logger=False):
    """fmpy's ``simulate_fmu`` of the FMU in a process of its own (the FMU's binary, loaded and freed by fmpy,
    stays out of the test process), its result read back: ``(structured array, output names[, log])``."""
    import json
    import subprocess
    import sys
    import tempfile

    md = read_model_description(str(path))
    h = float(md.defaultExperiment.stepSize) if step is None else step
    names = [v.name for v in md.modelVariables if v.causality == "output"]
    out = Path(tempfile.mkdtemp()) / "run.npy"
    job = {"fmu": str(path), "stop": stop, "h": h, "names": names, "inputs": inputs, "start": start_values or {},
           "out": str(out)}
    script = (
        "import json, sys, numpy as np\n"
        "from fmpy import simulate_fmu\n"
        "job = json.loads(sys.argv[1])\n"
        "inp = None\n"
        "if job['inputs']:\n"
        "    dtype = [('time', float)] + [(n, float) for n in job['inputs']]\n"
        "    v = list(job['inputs'].values())\n"
        "    inp = np.array([(0.0, *v), (job['stop'], *v)], dtype=dtype)\n"
        "log = []\n"
        "res = simulate_fmu(job['fmu'], stop_time=job['stop'], step_size=job['h'], output_interval=job['h'], input=inp,\n"
        "                   output=job['names'], start_values=job['start'], debug_logging=True,\n"
        "                   logger=lambda *a: log.append(' '.join(map(str, a))))\n"
        "np.save(job['out'], res)\n"
        "print(json.dumps(log[-50:]))\n")
    job["inputs"] = {fmi_name("torque", n): v for n, v in inputs.items()}
    p = subprocess.run([sys.executable, "-c", script, json.dumps(job)], capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr[-3000:]
    res = np.load(out)
    log = json.loads(p.stdout.strip().splitlines()[-1])
    return (res, names, log) if logger else (res, names)


def _compare(res, names, reference, outputs):
    """Every output at every communication point against the reference run's probes of the same sample."""
    assert len(res) == len(reference.time)
    np.testing.assert_allclose(res["time"], reference.time, rtol=0, atol=1e-12)
    for name, label in zip(names, outputs):
        ref = reference[label]
        np.testing.assert_allclose(res[name], ref, rtol=1e-9, atol=1e-9 * max(1.0, float(np.max(np.abs(ref)))),
                                   err_msg=name)


def test_the_i4_fmu_validates_and_equals_vproto_simulate(tmp_path, capsys):
    out = tmp_path / "i4.fmu"
    assert cli.main(["export-fmu", "i4_crank", "--out", str(out), "--input", "flywheel", "--parameter",
                     "shaft.K1.stiffness", "--rpm", "3000"]) == 0
    assert "FMU written to" in capsys.readouterr().out
    assert validate_fmu(str(out)) == []
    md = read_model_description(str(out))
    by_name = {v.name: v for v in md.modelVariables}
    assert by_name["torque.flywheel"].causality == "input"
    assert by_name["shaft.K1.stiffness"].causality == "parameter" and float(by_name["shaft.K1.stiffness"].start) == 322300.0
    assert by_name["rpm"].causality == "parameter" and float(by_name["rpm"].start) == 3000.0
    machine = vproto.load("i4_crank")
    assert {f"node.{n}.angle" for n in machine.node_names} <= set(by_name)
    stop = 3 * machine.cycle_angle / (3000 * np.pi / 30)  # three working cycles
    res, names = _fmu_run(out, stop, {"flywheel": 50.0}, {"shaft.K1.stiffness": 2.5e5})
    k1 = next(s for s in machine.shafts if s.name == "K1")
    changed = dataclasses.replace(machine, shafts=tuple(dataclasses.replace(s, stiffness=2.5e5) if s is k1 else s
                                                        for s in machine.shafts))
    ref = simulate(changed, vproto.SimConfig(rpm=3000, duration=stop), callbacks=[lambda t, a, s: {"flywheel": 50.0}])
    outputs = [v.description.split(" [")[0] for v in md.modelVariables if v.causality == "output"]
    _compare(res, names, ref, outputs)
    unchanged = simulate(machine, vproto.SimConfig(rpm=3000, duration=stop),
                         callbacks=[lambda t, a, s: {"flywheel": 50.0}])
    assert not np.allclose(unchanged["shaft/K1/torque"], ref["shaft/K1/torque"])  # the parameter took effect


def test_a_geared_train_fmu_with_inputs_on_both_sides_of_a_reversing_gear(tmp_path):
    model = tmp_path / "geared_pair.toml"
    model.write_text(TRAIN)
    out = export_fmu(model, tmp_path / "pair.fmu", inputs=["motor", "load"], rpm=1500.0)
    assert validate_fmu(str(out)) == []
    machine = vproto.load(str(model))
    stop = 4 * machine.cycle_angle / (1500 * np.pi / 30)
    torques = {"motor": 120.0, "load": -35.0}
    res, names = _fmu_run(out, stop, torques)
    md = read_model_description(str(out))
    outputs = [v.description.split(" [")[0] for v in md.modelVariables if v.causality == "output"]
    ref = simulate(machine, vproto.SimConfig(rpm=1500, duration=stop), callbacks=[lambda t, a, s: dict(torques)])
    _compare(res, names, ref, outputs)
    # the gear holds in the FMU's outputs: the wheel turns at -0.4 times the pinion
    np.testing.assert_allclose(res[fmi_name("node", "wheel", "speed")], -0.4 * res[fmi_name("node", "pinion", "speed")],
                               rtol=1e-6)


def test_a_step_that_is_not_a_whole_number_of_samples_fails_with_the_reason(tmp_path):
    out = export_fmu("i4_crank", tmp_path / "i4.fmu", rpm=3000.0)
    h, every, _ = run_sampling(vproto.load("i4_crank"), vproto.SimConfig(rpm=3000.0, cycles=1))
    res, _, messages = _fmu_run(out, 0.01, {}, step=1.5 * h * every, logger=True)
    assert len(res) <= 2  # the step is refused (fmi2Discard): the master stops at once
    assert any("whole number of the run's samples" in m and "logStatusError" in m for m in messages), messages


def test_the_air_engine_fmu_equals_vproto_simulate(tmp_path):
    """The air engine is a machine like any: its FMU (an input torque on the crank, the air cylinder's supply
    pressure a parameter) equals ``vproto.simulate`` of the machine with the same pressure and torque, two
    revolutions from a spinning start at 300 rev/min, every output at every sample."""
    out = export_fmu("air_engine", tmp_path / "air.fmu", inputs=["crank"],
                     parameters=["air_cylinder.cylinder.supply_pressure"], rpm=300.0)
    assert validate_fmu(str(out)) == []
    md = read_model_description(str(out))
    by_name = {v.name: v for v in md.modelVariables}
    assert float(by_name["air_cylinder.cylinder.supply_pressure"].start) == 0.24e6
    machine = vproto.load("air_engine")
    stop = 2 * 2 * np.pi / (300 * np.pi / 30)
    res, names = _fmu_run(out, stop, {"crank": 0.5}, {"air_cylinder.cylinder.supply_pressure": 0.4e6})
    cyl = machine.elements[0]
    changed = dataclasses.replace(machine, elements=(dataclasses.replace(cyl, supply_pressure=0.4e6),
                                                     *machine.elements[1:]))
    ref = simulate(changed, vproto.SimConfig(rpm=300, duration=stop), callbacks=[lambda t, a, s: {"crank": 0.5}])
    outputs = [v.description.split(" [")[0] for v in md.modelVariables if v.causality == "output"]
    _compare(res, names, ref, outputs)
    assert np.ptp(res[fmi_name("node", "crank", "speed")]) > 1.0  # the gas and the valves at work


@pytest.mark.parametrize("argv, words", [
    (["i4_crank", "--out", "i4.zip"], ["ending in .fmu"]),
    (["i4_crank", "--out", "i4.fmu", "--parameter", "shaft.K1.name"], ["--parameter", "name"]),
])
def test_export_refuses_what_it_cannot_make(argv, words, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert cli.main(["export-fmu", *argv]) == 2
    err = capsys.readouterr().err
    assert all(w in err for w in words), err
    with pytest.raises(UsageError):
        export_fmu("i4_crank", tmp_path / "a.zip")


def test_fmi_names_quote_what_is_no_identifier():
    assert fmi_name("node", "nose", "angle") == "node.nose.angle"
    assert fmi_name("node", "intermediate.3", "angle") == "node.'intermediate.3'.angle"
    assert fmi_name("node", "it's", "speed") == "node.'it\\'s'.speed"


def test_one_process_runs_the_fmu_again_and_again_and_exits_cleanly(tmp_path):
    """fmpy in one process: the same FMU three times (and the garbage collector between), equal runs, exit 0
    (pythonfmu 0.7 releases a reference it does not own per instance: the slave balances it)."""
    import subprocess
    import sys

    out = export_fmu("i4_crank", tmp_path / "i4.fmu", inputs=["flywheel"], rpm=3000.0, duration=0.004)
    script = tmp_path / "again.py"
    script.write_text(
        "import gc, sys, numpy as np\n"
        "from fmpy import simulate_fmu\n"
        "inp = np.array([(0.0, 20.0), (1.0, 20.0)], dtype=[('time', float), ('torque.flywheel', float)])\n"
        "ends = []\n"
        "for _ in range(3):\n"
        f"    r = simulate_fmu({str(out)!r}, stop_time=0.004, input=inp, output=['node.nose.angle'])\n"
        "    ends.append(float(r['node.nose.angle'][-1]))\n"
        "    gc.collect()\n"
        "x = [{} for _ in range(100000)]\n"
        "del x\n"
        "gc.collect()\n"
        "print(ends)\n")
    p = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]
    ends = eval(p.stdout.strip().splitlines()[-1])
    assert len(ends) == 3 and ends[0] == ends[1] == ends[2]
