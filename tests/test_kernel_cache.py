"""The kernel cache (vproto.sim.native, vproto.sim.kernel): compiled once per machine, only the kinds used.

* a run's kernel holds only the kinds it has records of (the I4 compiles no motor, mesh, CVT law);
* a kernel with one more kind, which has no records, writes bit-for-bit the same forces;
* the kernel is a file of the cache named by the hash of its text and of the sources it compiles,
  marked compiled once imported; the cache folder follows VPROTO_CACHE_DIR, NUMBA_CACHE_DIR or the
  user's cache folder, in a sub-folder of vproto's, numba's and Python's versions;
* a numba callback's key follows its code and the values it reads: the same function the same key in
  every process, a changed global a new one, an object it cannot name no key (compiled without the
  disk cache) — and such a callback still runs;
* a warm process maps the kernel's machine code without importing numba (nor scipy.linalg) and runs
  bit for bit as the process that compiled it; with the machine-code record damaged it goes through
  numba's own cache, the same run; a user file's numba callback is loaded from the cache by a
  second process, the same run;
* the saved object's undefined symbols are read from its ELF symbol table (the context's name among them);
* (``test_cli_rough_edges``) a second fresh process loads the kernel and says nothing of compiling.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from vproto.sim.elements import KINDS

pytestmark = pytest.mark.mujoco
ROOT = Path(__file__).resolve().parents[1]
CALLBACKS = ROOT / "examples" / "callbacks.py"


def _plan(machine, controllers=None):
    from vproto.mujoco.build import build_spec
    from vproto.sim.runtime import SimConfig, default_controllers, kernel_plan

    build = build_spec(machine, timestep=1e-4, integrator="RK4", driver=True, visuals=False)
    model = build.compile()
    ctrl = default_controllers(machine, SimConfig(rpm=3000.0, cycles=1)) if controllers is None else controllers
    return build, model, kernel_plan(machine, build, model, ctrl)


def test_the_kernel_compiles_only_the_kinds_a_run_uses(i4):
    from vproto.sim import kernel

    _, _, plan = _plan(i4)
    assert set(plan.kinds) == {k.NAME for k in KINDS if plan.records[k.NAME].size}
    assert "cylinder" in plan.kinds and "governor" in plan.kinds
    unused = {"motor", "mesh", "variator", "clutch", "road_load", "engine", "drive_torque", "ramp", "hold"}
    assert not unused & set(plan.kinds)
    source = kernel.kernel_source(plan.kinds)
    for name in unused:
        assert f"elements import {name} " not in source


def test_an_extra_kind_without_records_writes_the_same_forces(i4):
    from vproto.sim import kernel

    build, model, plan = _plan(i4)
    extra = ("ramp",) + plan.kinds  # KINDS order: ramp first
    assert plan.records["ramp"].size == 0
    rng = np.random.default_rng(7)
    for _ in range(3):
        qpos, qvel = rng.normal(size=model.nq), rng.normal(size=model.nv) * 40.0
        c = kernel.new_context()
        a, b = np.zeros(model.nv), np.zeros(model.nv)
        kernel.fill_context(c, plan, qpos, qvel, a, np.zeros(1))
        kernel.kernel_module(plan.kinds).body(c[0])
        kernel.fill_context(c, plan, qpos, qvel, b, np.zeros(1))
        kernel.kernel_module(extra).body(c[0])
        assert np.any(a != 0.0)
        np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(a, kernel.kernel_torques(plan, qpos, qvel))


def test_the_kernel_is_a_file_of_the_cache_named_by_its_source(i4):
    from vproto.sim import kernel, native

    _, _, plan = _plan(i4)
    module = kernel.kernel_module(plan.kinds)
    path = Path(module.__file__)
    assert path.parent == native.cache_dir()
    assert path.read_text() == kernel.kernel_source(plan.kinds)
    assert path.with_suffix(".done").is_file() and kernel.is_compiled(plan)
    assert native.module_name("crank_train_kernel", kernel.kernel_source(plan.kinds)) == path.stem
    assert native.module_name("crank_train_kernel", kernel.kernel_source(plan.kinds) + "#") != path.stem
    import numba

    import vproto
    assert native.cache_dir().name == (f"vproto{vproto.__version__}-numba{numba.__version__}-"
                                       f"py{sys.version_info[0]}{sys.version_info[1]}")


@pytest.mark.parametrize("env, expect", [({"VPROTO_CACHE_DIR": "{tmp}/v", "NUMBA_CACHE_DIR": "{tmp}/n"}, "{tmp}/v"),
                                         ({"NUMBA_CACHE_DIR": "{tmp}/n"}, "{tmp}/n/vproto"),
                                         ({"XDG_CACHE_HOME": "{tmp}/x"}, "{tmp}/x/vproto")])
def test_the_cache_folder_follows_the_environment(env, expect, tmp_path, monkeypatch):
    from vproto.sim import native

    for k in ("VPROTO_CACHE_DIR", "NUMBA_CACHE_DIR"):
        monkeypatch.delenv(k, raising=False)
    for k, v in env.items():
        monkeypatch.setenv(k, v.format(tmp=tmp_path))
    got = native.cache_dir.__wrapped__()
    assert got.parent == Path(expect.format(tmp=tmp_path)) and got.is_dir()


def _key_in_process(code: str) -> str:
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=ROOT,
                         env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"})
    assert run.returncode == 0, run.stderr
    return run.stdout.strip()


def test_a_callback_has_the_same_key_in_every_process():
    code = ("from vproto.sim.callbacks import load_callback; from vproto.sim.kernel import callable_key; "
            f"print(callable_key(load_callback('{CALLBACKS}:alternator_ripple_numba')))")
    first, second = _key_in_process(code), _key_in_process(code)
    assert first == second and len(first) == 64


def test_a_callback_key_follows_its_globals_and_refuses_what_it_cannot_name():
    import numba

    from vproto.sim.callbacks import load_callback
    from vproto.sim.kernel import callable_key

    fn = load_callback(f"{CALLBACKS}:alternator_ripple_numba")
    key = callable_key(fn)
    assert key is not None and callable_key(fn) == key
    module = fn.py_func.__globals__
    saved = module["RIPPLE"]
    try:
        module["RIPPLE"] = saved * 2.0
        assert callable_key(fn) != key
    finally:
        module["RIPPLE"] = saved
    assert callable_key(fn) == key

    gain = np.array([1.0, 2.0])

    @numba.njit
    def with_array(t, angle, speed, torque):
        torque[0] += gain[0] * t

    k1 = callable_key(with_array)
    gain[0] = 3.0
    assert k1 is not None and callable_key(with_array) != k1

    class Opaque:
        pass

    thing = Opaque()

    @numba.njit
    def with_object(t, angle, speed, torque):
        torque[0] += 0.0 if thing is None else 1.0

    assert callable_key(with_object) is None


def test_callbacks_cached_or_not_run_as_no_callback_would(i4):
    """A closure over a float (its key names the value: cached) and one over a tuple (no key: compiled
    in this process only), both adding zero torque: the run equals the run without callbacks."""
    import numba

    from vproto.sim.kernel import callable_key
    from vproto.sim.runtime import SimConfig, simulate

    scale, scales = 0.0, (0.0, 0.0)

    @numba.njit
    def zero(t, angle, speed, torque):
        torque[0] += scale * t

    @numba.njit
    def zero_too(t, angle, speed, torque):
        torque[1] += scales[1] * t

    assert callable_key(zero) is not None and callable_key(zero_too) is None
    cfg = SimConfig(rpm=3000.0, cycles=1)
    b = simulate(i4, cfg)
    for cbs in ([zero], [zero_too], [zero, zero_too]):
        np.testing.assert_array_equal(simulate(i4, cfg, callbacks=cbs).data, b.data)


def test_an_unwritable_cache_folder_falls_back_with_a_warning(tmp_path, monkeypatch):
    import os

    from vproto.sim import native

    if os.geteuid() == 0:  # root writes anywhere: a file where the folder should be stands in for it
        blocked = tmp_path / "file"
        blocked.write_text("")
        monkeypatch.setenv("VPROTO_CACHE_DIR", str(blocked))
    else:
        ro = tmp_path / "ro"
        ro.mkdir(mode=0o500)
        monkeypatch.setenv("VPROTO_CACHE_DIR", str(ro))
    with pytest.warns(RuntimeWarning, match="cannot be written"):
        got = native.cache_dir.__wrapped__()
    assert got.is_dir() and "vproto-cache-" in str(got)


_RUN = """
import json, sys
import vproto
from vproto.sim.callbacks import load_callback
from vproto.sim.runtime import SimConfig, simulate
cbs = [load_callback(sys.argv[1])] if len(sys.argv) > 1 else ()
r = simulate(vproto.load("i4_crank"), SimConfig(rpm=3000.0, duration=0.02), callbacks=cbs)
print(json.dumps({"numba": "numba" in sys.modules, "scipy.linalg": "scipy.linalg" in sys.modules,
                  "qvel": [float(v) for v in r.meta["final_qvel"]]}))
"""


def test_a_warm_process_runs_the_machine_code_without_numba(tmp_path):
    import json
    import os

    env = {**os.environ, "VPROTO_CACHE_DIR": str(tmp_path), "PYTHONPATH": str(ROOT)}
    env.pop("NUMBA_CACHE_DIR", None)

    def run(*args):
        out = subprocess.run([sys.executable, "-c", _RUN, *args], capture_output=True, text=True, timeout=300,
                             cwd=ROOT, env=env)
        assert out.returncode == 0, out.stderr
        return json.loads(out.stdout.strip().splitlines()[-1])

    cold, warm = run(), run()
    assert cold["numba"] and not warm["numba"] and not warm["scipy.linalg"]
    np.testing.assert_array_equal(warm["qvel"], cold["qvel"])
    records = list(tmp_path.rglob("crank_train_kernel_*.json"))
    assert len(records) == 1 and len(list(tmp_path.rglob("crank_train_kernel_*.o"))) == 2
    records[0].write_text("{")  # damaged: through numba's own cache
    damaged = run()
    assert damaged["numba"]
    np.testing.assert_array_equal(damaged["qvel"], cold["qvel"])

    user = f"{CALLBACKS}:alternator_ripple_numba"
    first, second = run(user), run(user)
    np.testing.assert_array_equal(second["qvel"], first["qvel"])
    assert first["qvel"] != cold["qvel"]  # the ripple acts


def test_the_undefined_symbols_of_the_saved_object(i4):
    from vproto.sim import kernel, kernel_cache

    _, _, plan = _plan(i4)
    kernel.callbacks(plan.kinds)
    name = kernel_cache.module_name("crank_train_kernel", kernel.kernel_source(plan.kinds))
    obj = (kernel_cache.cache_dir() / f"{name}.callback.o").read_bytes()
    names = kernel_cache.undefined_symbols(obj)
    assert kernel.SYMBOL in names and "NRT_MemInfo_call_dtor" in names
    assert kernel_cache.undefined_symbols(b"\xcf\xfa\xed\xfe" + obj[4:]) is None  # not ELF: numba's way
