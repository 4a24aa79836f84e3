"""vproto.studies.doe: orthogonal arrays, grey relational analysis, the sweep runner (serial, local pool, Dask)."""

from __future__ import annotations

import itertools
import json
import math
import os
from collections import Counter
from pathlib import Path

import _doe_cases as cases_mod
import numpy as np
import pytest

from vproto.studies import doe
from vproto.studies.doe import (
    ORTHOGONAL_ARRAYS,
    CaseFunctionError,
    DesignError,
    best_levels,
    case_id,
    choose_array,
    design,
    grey_relational,
    load_results,
    main_effects,
    orthogonal_array,
    run_cases,
)
from vproto.errors import VprotoError

# --------------------------------------------------------------------------------------------
# Orthogonal arrays
# --------------------------------------------------------------------------------------------


@pytest.mark.analytic
@pytest.mark.parametrize("name", list(ORTHOGONAL_ARRAYS))
def test_orthogonal_array_balance(name):
    """Every column has each level equally often; every pair of columns every level pair equally often."""
    arr = ORTHOGONAL_ARRAYS[name]
    n_runs = arr.shape[0]
    runs, rest = name[1:].split("(")
    assert n_runs == int(runs)
    expected_shape = {}  # "L18(2^1 3^7)" -> {2: 1, 3: 7}
    for part in rest.rstrip(")").split():
        s, k = part.split("^")
        expected_shape[int(s)] = int(k)
    levels = [int(arr[:, j].max()) + 1 for j in range(arr.shape[1])]
    assert Counter(levels) == expected_shape
    assert arr.min() == 0
    for j, s in enumerate(levels):
        counts = Counter(arr[:, j].tolist())
        assert sorted(counts) == list(range(s))
        assert set(counts.values()) == {n_runs // s}, (name, j, counts)
    for i, j in itertools.combinations(range(arr.shape[1]), 2):
        pairs = Counter(zip(arr[:, i].tolist(), arr[:, j].tolist()))
        assert len(pairs) == levels[i] * levels[j], (name, i, j)
        assert set(pairs.values()) == {n_runs // (levels[i] * levels[j])}, (name, i, j, pairs)
    assert not arr.flags.writeable


@pytest.mark.analytic
def test_galois_arrays_are_the_printed_tables():
    """The Galois-field construction reproduces Taguchi's printed L8 and L9 (levels counted from 1 there)."""
    l8 = [
        "1111111", "1112222", "1221122", "1222211",
        "2121212", "2122121", "2211221", "2212112",
    ]
    l9 = ["1111", "1222", "1333", "2123", "2231", "2312", "3132", "3213", "3321"]
    for name, table in (("L8(2^7)", l8), ("L9(3^4)", l9)):
        printed = np.array([[int(c) for c in row] for row in table]) - 1
        np.testing.assert_array_equal(ORTHOGONAL_ARRAYS[name], printed)
    # L16(4^5): the first 4-level row pattern after the trivial block, GF(4) with x^2 = x + 1
    np.testing.assert_array_equal(ORTHOGONAL_ARRAYS["L16(4^5)"][5] + 1, [2, 2, 1, 4, 3])
    np.testing.assert_array_equal(ORTHOGONAL_ARRAYS["L25(5^6)"][6] + 1, [2, 2, 3, 4, 5, 1])


@pytest.mark.analytic
@pytest.mark.parametrize(
    "levels, name",
    [
        ([2], "L4(2^3)"),
        ([2, 2, 2], "L4(2^3)"),
        ([2] * 4, "L8(2^7)"),
        ([2] * 7, "L8(2^7)"),
        ([3, 3], "L9(3^4)"),
        ([3] * 4, "L9(3^4)"),
        ([2] * 8, "L16(2^15)"),
        ([4, 4], "L16(4^5)"),
        ([4] * 5, "L16(4^5)"),  # the valve-timing study with 4 levels per factor
        ([2, 3], "L18(2^1 3^7)"),
        ([3] * 5, "L18(2^1 3^7)"),
        ([2] + [3] * 7, "L18(2^1 3^7)"),
        ([5] * 5, "L25(5^6)"),
        ([5] * 6, "L25(5^6)"),
        ([3] * 8, "L27(3^13)"),
        ([2] * 16, "L32(2^31)"),
    ],
)
def test_orthogonal_array_picks_the_smallest(levels, name):
    chosen, cols = choose_array(levels)
    assert chosen == name
    arr = orthogonal_array(levels)
    np.testing.assert_array_equal(arr, ORTHOGONAL_ARRAYS[name][:, cols])
    assert arr.shape == (ORTHOGONAL_ARRAYS[name].shape[0], len(levels))
    assert [int(arr[:, j].max()) + 1 for j in range(len(levels))] == levels


@pytest.mark.analytic
def test_orthogonal_array_dummy_levels_and_errors():
    with pytest.raises(DesignError, match="dummy_levels=True") as err:
        orthogonal_array([2, 2, 3])  # no standard array has two 2-level and a 3-level column
    assert isinstance(err.value, (VprotoError, ValueError))
    arr = orthogonal_array([2, 2, 3], dummy_levels=True)  # L9 with dummy levels
    assert arr.shape == (9, 3)
    assert Counter(arr[:, 0].tolist()) == {0: 6, 1: 3}  # level 3 of the column repeats level 1
    assert Counter(arr[:, 2].tolist()) == {0: 3, 1: 3, 2: 3}
    for bad in ([], [1], [2.5], [7, 7], [4] * 6):
        with pytest.raises(DesignError):
            orthogonal_array(bad)


@pytest.mark.analytic
def test_design_maps_rows_to_values():
    factors = {"p_in_mpa": [0.6, 0.8, 1.0], "advance_deg": [0, 5, 10], "mode": ["a", "b", "c"]}
    rows = design(factors)
    assert len(rows) == 9
    assert list(rows[0]) == list(factors)
    arr = orthogonal_array([3, 3, 3])
    for row, idx in zip(rows, arr):
        assert row == {f: factors[f][k] for f, k in zip(factors, idx)}
    with pytest.raises(DesignError, match="'x'"):
        design({"x": [1]})


# --------------------------------------------------------------------------------------------
# Grey relational analysis
# --------------------------------------------------------------------------------------------


@pytest.mark.analytic
def test_grey_relational_hand_checked():
    """3 runs x 2 responses: power (larger is better), temperature (smaller is better), weights 0.4 / 0.6.

    normalised   power (x-1)/(4-1):      0,   1/3, 1
                 temp  (260-x)/(260-200): 0,   1,   1/2
    deviations   |1 - x*|: power 1, 2/3, 0;  temp 1, 0, 1/2  ->  Δmin = 0, Δmax = 1
    ξ = (0 + 0.5*1) / (Δ + 0.5*1):  Δ=1 -> 1/3,  Δ=2/3 -> 3/7,  Δ=0 -> 1,  Δ=1/2 -> 1/2
    grades  run 0: 0.4/3 + 0.6/3       = 1/3
            run 1: 0.4*3/7 + 0.6*1     = 0.771428...
            run 2: 0.4*1 + 0.6/2       = 0.7
    ranking 1, 2, 0 (run 2 has the best power, run 1 wins on the heavier temperature weight)
    """
    responses = [[1.0, 260.0], [2.0, 200.0], [4.0, 230.0]]
    coeff, grades, ranking = grey_relational(responses, [True, False], [0.4, 0.6])
    np.testing.assert_allclose(coeff, [[1 / 3, 1 / 3], [3 / 7, 1.0], [1.0, 0.5]], rtol=1e-12)
    np.testing.assert_allclose(grades, [1 / 3, 0.4 * 3 / 7 + 0.6, 0.7], rtol=1e-12)
    assert ranking.tolist() == [1, 2, 0]
    # weights are scaled to sum 1; zeta = 1: ξ = 1 / (Δ + 1) -> 1/2, 3/5, 1, 2/3
    res = grey_relational(responses, [True, False], [2, 3], zeta=1.0)
    np.testing.assert_allclose(res.coefficients, [[0.5, 0.5], [0.6, 1.0], [1.0, 2 / 3]], rtol=1e-12)
    np.testing.assert_allclose(res.grades, [0.5, 0.4 * 0.6 + 0.6, 0.4 + 0.4], rtol=1e-12)


@pytest.mark.analytic
def test_grey_relational_source_variant_hand_checked():
    """Xu et al. (2014) eqs. 17-19: targets D* = (4, 200), projection weights w_j^2 / sqrt(sum w^2).

    D / D*       power 0.25, 0.5, 1;   temp 1.3, 1.0, 1.15
    Δ = |1-D/D*| power 0.75, 0.5, 0;   temp 0.3, 0, 0.15   ->  Δmin = 0, Δmax = 0.75, ζΔmax = 0.375
    ξ = 0.375 / (Δ + 0.375): 1/3, 3/7, 1;  5/9, 1, 5/7
    W = (0.16, 0.36) / sqrt(0.52)
    """
    responses = [[1.0, 260.0], [2.0, 200.0], [4.0, 230.0]]
    coeff, grades, ranking = grey_relational(responses, [True, False], [0.4, 0.6], reference=[4.0, 200.0],
                                             projection=True)
    np.testing.assert_allclose(coeff, [[1 / 3, 5 / 9], [3 / 7, 1.0], [1.0, 5 / 7]], rtol=1e-12)
    w = np.array([0.16, 0.36]) / math.sqrt(0.52)
    np.testing.assert_allclose(grades, [w[0] / 3 + w[1] * 5 / 9, w[0] * 3 / 7 + w[1], w[0] + w[1] * 5 / 7])
    assert ranking.tolist() == [1, 2, 0]


@pytest.mark.analytic
def test_grey_relational_edge_cases_and_errors():
    # a response equal in every run does not discriminate (ξ = 1 throughout)
    coeff, grades, _ = grey_relational([[1.0, 5.0], [2.0, 5.0]], [True, True])
    np.testing.assert_allclose(coeff[:, 1], 1.0)
    np.testing.assert_allclose(grades, [0.5 * (1 / 3) + 0.5, 1.0])
    # one response, 1-D input
    _, grades, ranking = grey_relational([3.0, 1.0, 2.0], [False])
    assert ranking.tolist() == [1, 2, 0]
    for args, kw in [
        (([[1, 2]], [True]), {}),  # wrong number of flags
        (([[1, 2]], [True, True], [1.0]), {}),  # wrong number of weights
        (([[1, 2]], [True, True], [-1.0, 2.0]), {}),
        (([[1, 2]], [True, True]), {"zeta": 0.0}),
        (([[1, np.nan]], [True, True]), {}),
        (([[1, 2]], [True, True]), {"reference": [1.0, 0.0]}),
    ]:
        with pytest.raises(DesignError):
            grey_relational(*args, **kw)


@pytest.mark.analytic
def test_best_levels_recover_an_additive_response():
    """y = sum of per-factor level effects on L25(5^6): the main-effect means are effect + constant."""
    rng = np.random.default_rng(7)
    factors = {f"f{k}": [10 * k + v for v in range(5)] for k in range(6)}
    effects = {f: rng.permutation(np.linspace(-1.0, 1.0, 5)) * (k + 1) for k, f in enumerate(factors)}
    rows = design(factors)
    assert len(rows) == 25

    def response(noise):
        return np.array([sum(effects[f][factors[f].index(r[f])] for f in factors) for r in rows]) + noise

    y = response(0.0)
    table = main_effects(rows, y)
    const = y.mean()
    for f, values in factors.items():
        np.testing.assert_allclose([table.means[f][v] for v in values], effects[f] + const - effects[f].mean(),
                                   atol=1e-12)
    truth = {f: factors[f][int(np.argmax(effects[f]))] for f in factors}
    assert table.best == truth
    assert best_levels(rows, y) == truth
    assert [table.rank[f] for f in factors] == [6, 5, 4, 3, 2, 1]  # larger effect range, more influential
    assert "delta" in table.format()
    # with noise well below the level spacing (0.5): level means average 5 runs each
    noisy = response(rng.normal(0.0, 0.1, len(rows)))
    assert best_levels(rows, noisy) == truth
    with pytest.raises(DesignError):
        main_effects(rows, y[:-1])


# --------------------------------------------------------------------------------------------
# Sweep runner
# --------------------------------------------------------------------------------------------

CASES = [{"a": a, "b": b} for a, b in [(0.5, 1), (1.0, 2), (1.5, 3), (2.0, 1), (2.5, 2), (3.0, 0)]]


def _calls(marker_dir: Path, prefix: str = "") -> Counter:
    return Counter(p.name.split(".")[0] for p in marker_dir.glob(f"{prefix}*.call"))


def _record_files(out_dir: Path) -> list[Path]:
    return sorted(out_dir.iterdir())


@pytest.fixture(scope="module")
def dask_client():
    distributed = pytest.importorskip("dask.distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=":0") as cluster, distributed.Client(cluster) as client:
        yield client


@pytest.mark.distributed
def test_case_id_is_stable():
    a = case_id({"x": 1.5, "name": "p", "v": [1, 2]})
    assert a == case_id({"v": [1, 2], "name": "p", "x": 1.5})  # key order does not matter
    assert a == case_id({"x": np.float64(1.5), "name": "p", "v": np.array([1, 2])})
    assert a != case_id({"x": 1.5000001, "name": "p", "v": [1, 2]})
    assert len(a) == 16 and int(a, 16) >= 0


@pytest.mark.distributed
def test_serial_local_dask_give_the_same_results(tmp_path, dask_client):
    results = {}
    for executor, kw in [("serial", {}), ("local", {"workers": 2}), ("dask", {"client": dask_client})]:
        out = tmp_path / executor
        res = run_cases(cases_mod.poly, CASES, out, executor=executor, progress=False, **kw)
        assert [r.params for r in res] == CASES
        assert all(r.ok and not r.cached for r in res)
        assert sorted(p.name for p in out.iterdir()) == sorted(f"{case_id(c)}.json" for c in CASES)
        if executor != "serial":
            assert all(r.info["pid"] != os.getpid() for r in res)  # ran in worker processes
        results[executor] = [(r.id, r.result) for r in res]
        on_disk = {r.id: r.result for r in load_results(out)}
        assert on_disk == dict(results[executor])
    assert results["serial"] == results["local"] == results["dask"]
    assert results["serial"][1][1] == {"y": 7.0, "vec": [0.0, 1.0], "n": 2}


@pytest.mark.distributed
def test_dask_with_its_own_local_cluster(tmp_path):
    pytest.importorskip("dask.distributed")
    res = run_cases(cases_mod.poly, CASES[:3], tmp_path, executor="dask", workers=2, progress=False)
    assert [r.result["y"] for r in res] == [c["a"] ** 2 + 3 * c["b"] for c in CASES[:3]]


@pytest.mark.distributed
@pytest.mark.parametrize("executor", ["serial", "local", "dask"])
def test_failing_case_is_recorded_and_the_others_finish(tmp_path, executor, request):
    kw = {"client": request.getfixturevalue("dask_client")} if executor == "dask" else {"workers": 2}
    cases = [{"x": x, "bad": 3} for x in range(6)]
    res = run_cases(cases_mod.fails_on, cases, tmp_path, executor=executor, progress=False, **kw)
    assert [r.status for r in res] == ["ok", "ok", "ok", "error", "ok", "ok"]
    assert [r.result["y"] for r in res if r.ok] == [0, 1, 4, 16, 25]
    bad = res[3]
    assert bad.result is None and "ValueError: case x=3 is the bad one" in bad.error and "Traceback" in bad.error
    record = json.loads((tmp_path / f"{bad.id}.json").read_text())
    assert record["params"] == {"x": 3, "bad": 3}
    assert record["status"] == "error" and "fails_on" in record["error"]
    assert record["function"] == "_doe_cases:fails_on"


@pytest.mark.distributed
@pytest.mark.parametrize("executor", ["local", "dask"])
def test_case_that_kills_its_worker_loses_no_other(tmp_path, executor):
    """os._exit in the worker (as a segfault or an out-of-memory kill): only that case fails."""
    if executor == "dask":
        pytest.importorskip("dask.distributed")  # its own cluster: the crashes kill and restart workers
    res = run_cases(cases_mod.crash_on, [{"x": x, "bad": 2} for x in range(6)], tmp_path, executor=executor,
                    workers=2, progress=False)
    assert [r.status for r in res] == ["ok", "ok", "error", "ok", "ok", "ok"]
    assert "worker process died" in res[2].error
    assert json.loads((tmp_path / f"{res[2].id}.json").read_text())["params"] == {"x": 2, "bad": 2}


@pytest.mark.distributed
def test_resume_skips_finished_cases_and_reruns_failed_ones(tmp_path):
    out, marks = tmp_path / "out", tmp_path / "marks"
    marks.mkdir()
    cases = [{"x": x, "bad": 3, "marker_dir": str(marks)} for x in range(6)]
    # an interrupted sweep: only the first four cases were run
    first = run_cases(cases_mod.fails_on, cases[:4], out, executor="local", workers=2, progress=False)
    assert [r.ok for r in first] == [True, True, True, False]
    assert _calls(marks) == {f"fails_on-{x}": 1 for x in range(4)}
    # the full sweep again: cases 0-2 come from their records, the failed 3 and the new 4, 5 are run
    second = run_cases(cases_mod.fails_on, cases, out, executor="local", workers=2, progress=False)
    assert [r.cached for r in second] == [True, True, True, False, False, False]
    assert [r.result for r in second[:3]] == [r.result for r in first[:3]]
    assert _calls(marks) == {"fails_on-0": 1, "fails_on-1": 1, "fails_on-2": 1, "fails_on-3": 2,
                             "fails_on-4": 1, "fails_on-5": 1}
    # resume=False recomputes; duplicate cases are run once
    run_cases(cases_mod.fails_on, [cases[0], cases[0]], out, executor="serial", progress=False, resume=False)
    assert _calls(marks)["fails_on-0"] == 2


@pytest.mark.distributed
def test_interrupted_serial_sweep_keeps_finished_records(tmp_path):
    out, marks = tmp_path / "out", tmp_path / "marks"
    marks.mkdir()
    cases = [{"x": x, "stop": 2, "marker_dir": str(marks)} for x in range(4)]
    with pytest.raises(KeyboardInterrupt):
        run_cases(cases_mod.interrupt_on, cases, out, executor="serial", progress=False)
    assert len(list(out.glob("*.json"))) == 2  # cases 0 and 1 finished before the interrupt
    cases = [dict(c, stop=-1) for c in cases]  # parameters changed: new ids, all run
    res = run_cases(cases_mod.interrupt_on, cases, out, executor="serial", progress=False)
    assert all(r.ok and not r.cached for r in res)


@pytest.mark.distributed
def test_records_are_written_as_cases_finish_and_atomically(tmp_path, monkeypatch):
    out = tmp_path / "out"
    # serial: case i starts when the i records before it are on disk
    res = run_cases(cases_mod.files_seen, [{"i": i, "out_dir": str(out)} for i in range(4)], out,
                    executor="serial", progress=False)
    assert [r.result["seen"] for r in res] == [0, 1, 2, 3]
    for p in _record_files(out):  # only complete <id>.json records, no temporary files
        assert not p.name.startswith(".")
        assert json.loads(p.read_text())["status"] == "ok"

    # the rename of the third record fails (disk full, a kill): no partial or temporary file is left
    out2 = tmp_path / "out2"
    real_replace, calls = os.replace, []

    def failing_replace(src, dst):
        calls.append(dst)
        if len(calls) == 3:
            raise OSError(28, "No space left on device")
        return real_replace(src, dst)

    monkeypatch.setattr(os, "replace", failing_replace)
    with pytest.raises(OSError, match="No space"):
        run_cases(cases_mod.poly, CASES, out2, executor="serial", progress=False)
    monkeypatch.setattr(os, "replace", real_replace)
    files = _record_files(out2)
    assert len(files) == 2 and all(not p.name.startswith(".") for p in files)
    assert all(json.loads(p.read_text())["status"] == "ok" for p in files)
    res = run_cases(cases_mod.poly, CASES, out2, executor="serial", progress=False)
    assert sum(r.cached for r in res) == 2 and all(r.ok for r in res)


@pytest.mark.distributed
def test_unpicklable_function_is_refused_clearly(tmp_path):
    def nested(x):
        return {"x": x}

    for fn in (lambda x: {"x": x}, nested):
        for executor in ("local", "dask"):
            with pytest.raises(CaseFunctionError, match="top-level function of an importable module"):
                run_cases(fn, [{"x": 1}], tmp_path, executor=executor, progress=False)
    # serial runs in this process: any callable works there
    assert run_cases(nested, [{"x": 1}], tmp_path, executor="serial", progress=False)[0].result == {"x": 1}


@pytest.mark.distributed
def test_bad_inputs_and_bad_results(tmp_path):
    with pytest.raises(DesignError, match="executor"):
        run_cases(cases_mod.poly, CASES, tmp_path, executor="threads")
    with pytest.raises(DesignError, match="case 1"):
        run_cases(cases_mod.poly, [{"a": 1, "b": 1}, {"a": object(), "b": 1}], tmp_path)
    res = run_cases(cases_mod.not_a_dict, [{"x": 1}], tmp_path, executor="serial", progress=False)
    assert res[0].status == "error" and "must return a JSON-able dict" in res[0].error


@pytest.mark.distributed
def test_progress_bar_on_stderr(tmp_path, capsys):
    run_cases(cases_mod.fails_on, [{"x": x} for x in range(5)], tmp_path, executor="serial", progress=True)
    err = capsys.readouterr().err
    assert "5/5 cases (1 failed, 0 resumed)" in err
    assert "1 of 5 cases failed" in err and str(tmp_path) in err
    run_cases(cases_mod.fails_on, [{"x": x} for x in range(5)], tmp_path, executor="serial", progress=True)
    assert "5/5 cases (1 failed, 4 resumed)" in capsys.readouterr().err
    run_cases(cases_mod.fails_on, [{"x": 0}], tmp_path, executor="serial", progress=False)
    assert capsys.readouterr().err == ""


def test_module_exports():
    assert set(doe.__all__) <= set(dir(doe))


@pytest.mark.distributed
def test_a_failing_dask_shutdown_loses_no_result(tmp_path, monkeypatch):
    """Dask's LocalCluster.close can raise while a nanny restarts a worker (seen on a loaded
    machine: ``AssertionError: can only join a started process``); the cases are recorded by then,
    so the study returns them all and warns."""
    distributed = pytest.importorskip("dask.distributed")
    real_close = distributed.LocalCluster.close

    def close(self, *args, **kwargs):
        real_close(self, *args, **kwargs)
        raise AssertionError("can only join a started process")

    monkeypatch.setattr(distributed.LocalCluster, "close", close)
    with pytest.warns(RuntimeWarning, match="closing the local Dask LocalCluster failed .* results are complete"):
        res = run_cases(cases_mod.fails_on, [{"x": x, "bad": 99} for x in range(3)], tmp_path, executor="dask",
                        workers=2, progress=False)
    assert [r.status for r in res] == ["ok", "ok", "ok"]
    assert all((tmp_path / f"{r.id}.json").is_file() for r in res)
