"""Fast paths equal the slow ones they stand in for.

* the modal pairing's shortcut (each damped mode's best undamped partner distinct: the sum of the row
  maxima, which bounds every assignment) gives the Hungarian method's total on random MAC matrices;
* a pressure-table prefix is read once per load and again when a file changes (mtime, size); the
  tables it returns are read-only and shared by the cylinders that name it;
* a time-domain run imports no trimesh (its visual meshes are built only for recordings and exports),
  and its MuJoCo model without visuals steps exactly as with them;
* a table read at once (numpy converting the numbers) equals the table read line by line, and a table
  with a faulty line is read line by line to name it;
* the generalised symmetric eigenproblem by numpy (Cholesky reduction, as LAPACK's ``sygvd``) equals
  scipy's on random positive-definite pencils over a wide spread of scales, J-orthonormal;
* a fresh ``vproto`` process runs one BLAS thread unless the user chose a number (the threads only
  spin on matrices this small).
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


def test_a_table_read_at_once_equals_the_table_read_line_by_line(tmp_path):
    from vproto.errors import ModelError
    from vproto.model.pressure import parse_at_once, parse_by_line, read_pressure_table

    for path in sorted((ROOT / "examples" / "pressure").glob("cylpress.*")):
        text = path.read_text()
        fast = parse_at_once(text)
        assert fast is not None
        np.testing.assert_array_equal(fast, parse_by_line(path, text))
    text = "# angle, bar\n" + "".join(f"{a}, {1.0 + a / 100.0}  # c\n" for a in range(0, 720, 30))
    assert parse_at_once(text) is not None
    np.testing.assert_array_equal(parse_at_once(text), parse_by_line(Path("t"), text))
    bad = text.replace("90, 1.9", "90, -1.9")
    assert parse_at_once(bad) is None
    f = tmp_path / "p.1000"
    f.write_text(bad)
    with pytest.raises(ModelError, match="line 5.*pressure >= 0 bar"):
        read_pressure_table(f, 1000.0)


def test_the_numpy_generalised_eigensolution_equals_scipys():
    import scipy.linalg

    from vproto.lumped.modes import generalized_eigh

    rng = np.random.default_rng(5)
    for _ in range(200):
        n = int(rng.integers(1, 40))
        j = 10.0 ** rng.uniform(-4, 3, n)  # inertias from a damper ring to a flywheel
        a = rng.normal(size=(n, n)) * 0.1
        J = np.diag(j) + a @ a.T * j.min()
        b = rng.normal(size=(n, n))
        K = (b @ b.T) * 10.0 ** rng.uniform(2, 8)
        w2, phi = generalized_eigh(K, J)
        w2s, _ = scipy.linalg.eigh(K, J)
        np.testing.assert_allclose(w2, w2s, rtol=1e-9, atol=1e-12 * w2s.max())
        np.testing.assert_allclose(phi.T @ J @ phi, np.eye(n), atol=1e-9)
        np.testing.assert_allclose(K @ phi, J @ phi * w2, atol=1e-8 * np.abs(K).max())


@pytest.mark.parametrize("env, expect", [({}, "1"), ({"OPENBLAS_NUM_THREADS": "2"}, "2"),
                                         ({"OMP_NUM_THREADS": "2"}, "None")])
def test_a_fresh_cli_process_runs_one_blas_thread_unless_told(env, expect):
    code = ("import os; from vproto.cli import single_threaded_blas; single_threaded_blas(); "
            "print(os.environ.get('OPENBLAS_NUM_THREADS'))")
    base = {k: v for k, v in os.environ.items() if k not in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS")}
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, cwd=ROOT,
                         env={**base, **env})
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip() == expect
