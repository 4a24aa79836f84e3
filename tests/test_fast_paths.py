"""Fast paths equal the slow ones they stand in for.

* the modal pairing's shortcut (each damped mode's best undamped partner distinct: the sum of the row
  maxima, which bounds every assignment) gives the Hungarian method's total on random MAC matrices;
* a pressure-table prefix is read once per load and again when a file changes (mtime, size); the
  tables it returns are read-only and shared by the cylinders that name it;
* a time-domain run imports no trimesh (its visual meshes are built only for recordings and exports),
  and its MuJoCo model without visuals steps exactly as with them.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_the_pairing_shortcut_gives_the_optimal_total():
    from scipy.optimize import linear_sum_assignment

    from vproto.lumped.modes import best_pairing

    rng = np.random.default_rng(11)
    shortcut = 0
    for _ in range(3000):
        n = int(rng.integers(1, 9))
        m = n + int(rng.integers(0, 3))
        mac = rng.random((n, m)) ** 4
        if rng.random() < 0.5:  # near-diagonal, as for lightly damped trains
            mac[:, :n] += 3.0 * np.eye(n)
        rows, cols = best_pairing(mac)
        r2, c2 = linear_sum_assignment(-mac)
        assert len(set(cols.tolist())) == len(cols) == n
        np.testing.assert_allclose(mac[rows, cols].sum(), mac[r2, c2].sum(), rtol=1e-14)
        shortcut += int(np.unique(np.argmax(mac, axis=1)).size == n)
    assert shortcut > 1000  # the shortcut was taken


def test_a_pressure_prefix_is_read_once_until_a_file_changes(tmp_path):
    from vproto.model.files import load_machine

    src = ROOT / "examples"
    shutil.copy(src / "i4_crank.toml", tmp_path / "i4_crank.toml")
    shutil.copytree(src / "pressure", tmp_path / "pressure")
    a = load_machine(tmp_path / "i4_crank.toml")
    b = load_machine(tmp_path / "i4_crank.toml")
    p = a.cylinders[0].pressure
    assert p is b.cylinders[0].pressure and p is a.cylinders[1].pressure
    assert not p.tables[0].pressure.flags.writeable
    f = Path(p.tables[0].source)
    lines = f.read_text().splitlines()
    k = next(i for i, line in enumerate(lines) if line.strip() and not line.startswith("#"))
    ang, bar = lines[k].split()
    lines[k] = f"{ang} {float(bar) + 1.0:.5f}"
    f.write_text("\n".join(lines) + "\n")
    os.utime(f, ns=(f.stat().st_atime_ns, f.stat().st_mtime_ns + 10**9))
    c = load_machine(tmp_path / "i4_crank.toml")
    q = c.cylinders[0].pressure
    assert q is not p
    assert q.tables[0].pressure[0] != p.tables[0].pressure[0] or \
        not np.array_equal(q.tables[0].pressure, p.tables[0].pressure)


@pytest.mark.mujoco
def test_a_run_imports_no_trimesh_and_steps_as_the_model_with_visuals(i4):
    code = ("import sys, vproto; r = vproto.simulate(vproto.load('i4_crank'), vproto.SimConfig(rpm=3000, cycles=1)); "
            "print('trimesh' in sys.modules)")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip().splitlines()[-1] == "False"

    import mujoco

    from vproto.mujoco.build import build_spec

    out = []
    for visuals in (True, False):
        b = build_spec(i4, timestep=1e-4, integrator="RK4", driver=True, visuals=visuals)
        m = b.compile()
        d = mujoco.MjData(m)
        d.qvel[:] = 100.0
        mujoco.mj_step(m, d, nstep=200)
        out.append(np.concatenate([d.qpos, d.qvel]))
    np.testing.assert_array_equal(out[0], out[1])
