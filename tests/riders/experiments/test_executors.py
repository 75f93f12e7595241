"""The executors (serial, local pool, Dask) and the result cache of riders.experiments."""

from __future__ import annotations

import functools
import json
import math
import os
import re
import socket
import time
import warnings

import numpy as np
import pytest

from riders.experiments import (
    CacheError,
    CacheWarning,
    ExecutorError,
    LocalExecutor,
    ResultCache,
    Runner,
    SerialExecutor,
    make_executor,
    parse_executor,
    task_label,
)
from riders.experiments.cache import decode, encode, roundtrip
from riders.identification import IdentificationSettings
from riders.studies.validation import case_inputs, paper_cases, run_case_job, validate_runs
from tests.helpers import ROOT

#: A light identification: the executor/cache tests check plumbing, not accuracy.
LIGHT = IdentificationSettings(n_walk=8, n_score=3, n_polish=1, max_nfev=8, refit_walk=4, refit_polish=1)
CASES = [c for c in paper_cases() if c.name in ("table3-252", "table3-191")]


def _without_times(records):
    return [{k: v for k, v in r.items() if not k.startswith("time_")} for r in records]


def _validate(runner, seeds=(0,), cases=CASES, settings=LIGHT):
    return validate_runs(cases, seeds=seeds, settings=settings, duration=12.0, runner=runner)


def square(x):
    return {"x": x, "y": float(x) ** 0.5, "arr": np.arange(3) * x}


def die_once(marker):
    """Kill the worker process the first time (marker file absent), answer the second time."""
    if not os.path.exists(marker):
        with open(marker, "w") as f:
            f.write("died")
        os._exit(1)
    return os.getpid()


CALLS: list = []


def counted(x):
    CALLS.append(x)
    return x * 10


# ---------------------------------------------------------------------------------- executors
def test_parse_executor_accepts_the_three_forms_and_names_a_bad_one():
    assert parse_executor("local").kind == "local"
    assert parse_executor("dask").kind == "dask"
    spec = parse_executor("dask://127.0.0.1:8786")
    assert (spec.kind, spec.address) == ("dask-address", "tcp://127.0.0.1:8786")
    assert parse_executor("dask://[::1]:8786").address == "tcp://[::1]:8786"
    with pytest.raises(ExecutorError, match="unknown executor 'ray'"):
        parse_executor("ray")
    for bad in ("dask://", "dask://host", "dask://host:port", "dask://host:99999", "dask://a b:1"):
        with pytest.raises(ExecutorError, match="HOST:PORT"):
            parse_executor(bad)
    with pytest.raises(ExecutorError, match="workers"):
        make_executor("local", workers=0)
    assert isinstance(make_executor("local", workers=1), SerialExecutor)


def test_local_pool_keeps_order_reports_errors_and_survives_a_dead_worker(tmp_path):
    with LocalExecutor(2) as ex:
        assert ex.map(square, [1, 4, 9])[1]["y"] == 2.0
        errors = ex.map(math.sqrt, [4.0, -1.0], on_error=lambda item, exc: f"{item}: {type(exc).__name__}")
        assert errors == [2.0, "-1.0: ValueError"]
        # the first call kills its worker: the pool is restarted and the case run again
        pids = ex.map(die_once, [str(tmp_path / "marker")])
        assert isinstance(pids[0], int) and (tmp_path / "marker").exists()


# -------------------------------------------------------------------------------------- cache
def test_cache_encoding_is_exact_json():
    value = {
        "a": 0.1 + 0.2,
        "b": [float("nan"), float("inf"), -0.0],
        "c": np.array([[1e-300, 2.5], [np.pi, -7.0]]),
        "z": np.array([1 + 2j, -3.5j]),
        "k": complex(1.5, -2),
        "i": np.int64(7),
        "t": (1, 2),
        "flag": np.bool_(True),
    }
    text = json.dumps(encode(value), allow_nan=False)  # strict JSON, no pickle
    back = decode(json.loads(text))
    assert back["a"] == value["a"] and math.isnan(back["b"][0]) and back["b"][1] == math.inf
    assert math.copysign(1.0, back["b"][2]) == -1.0
    assert back["c"].dtype == np.float64 and np.array_equal(back["c"], value["c"])
    assert np.array_equal(back["z"], value["z"]) and back["k"] == value["k"]
    assert back["i"] == 7 and back["t"] == [1, 2] and back["flag"] is True
    with pytest.raises(TypeError, match="cannot cache"):
        encode(object())


def test_cache_reuses_recomputes_changed_cases_and_warns_on_a_corrupt_entry(tmp_path):
    CALLS.clear()
    runner = Runner("local", workers=1, cache=tmp_path / "c", progress=False)
    inputs = [{"x": x, "setting": 1} for x in range(4)]
    assert runner.run(counted, range(4), inputs=inputs) == [0, 10, 20, 30]
    assert CALLS == [0, 1, 2, 3]
    CALLS.clear()
    assert runner.run(counted, range(4), inputs=inputs) == [0, 10, 20, 30]
    assert CALLS == []  # all read back
    changed = [dict(d, setting=2) if d["x"] == 2 else d for d in inputs]
    assert runner.run(counted, range(4), inputs=changed) == [0, 10, 20, 30]
    assert CALLS == [2]  # only the case whose setting changed
    # a corrupt entry (truncated file) is recomputed with a warning, and rewritten
    key = runner.cache.key(inputs[1], roots=[counted.__module__])
    path = runner.cache.path(key)
    path.write_text(path.read_text()[:10])
    CALLS.clear()
    with pytest.warns(CacheWarning, match="corrupt"):
        assert runner.run(counted, range(4), inputs=inputs) == [0, 10, 20, 30]
    assert CALLS == [1]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        runner.run(counted, range(4), inputs=inputs)  # repaired: no warning
    # an entry of another key (a copied file) is not trusted
    other = runner.cache.path(runner.cache.key(inputs[3], roots=[counted.__module__]))
    other.write_text(path.read_text())
    with pytest.warns(CacheWarning, match="not an entry of this key"):
        runner.run(counted, range(4), inputs=inputs)
    # the key depends on the code: another module list gives another key
    assert runner.cache.key(inputs[0], ["riders.paper"]) != runner.cache.key(inputs[0])


def test_cache_folder_must_be_writable(tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    with pytest.raises(CacheError, match="a-file"):
        ResultCache(blocker)
    with pytest.raises(CacheError, match="not writable"):
        ResultCache(blocker / "sub")


def test_validation_is_cached_per_case_and_seed(tmp_path):
    with Runner("local", workers=2, cache=tmp_path, progress=False) as runner:
        first = _validate(runner, seeds=(0,))
        assert runner.computed == 2 and runner.reused == 0
        again = _validate(runner, seeds=(0, 1))  # one new seed: only its two runs are computed
        assert runner.computed == 4 and runner.reused == 2
    assert first.records == again.records[::2]
    assert all("error" not in r for r in again.records)


# --------------------------------------------------------------------------------------- Dask
def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_unreachable_scheduler_is_a_clear_error_not_a_hang():
    pytest.importorskip("distributed")
    port = _free_port()  # closed again: nothing listens there
    t0 = time.perf_counter()
    with pytest.raises(ExecutorError, match=f"127.0.0.1:{port}.*within 2 s"):
        make_executor(f"dask://127.0.0.1:{port}", timeout=2.0)
    assert time.perf_counter() - t0 < 60


@pytest.mark.slow
def test_results_are_bit_identical_on_every_executor(tmp_path):
    """Serial, a local pool and a real Dask LocalCluster (2 worker processes, 1 thread each)
    give the same records, bit for bit; Dask also reruns the case of a worker that died."""
    distributed = pytest.importorskip("distributed")
    serial = _validate(Runner("local", workers=1, cache=tmp_path / "serial", progress=False))
    with Runner("local", workers=2, cache=tmp_path / "pool", progress=False) as runner:
        pool = _validate(runner)
    with Runner("dask", workers=2, cache=tmp_path / "dask", progress=False) as runner:
        assert isinstance(runner.executor.client, distributed.Client)
        assert len(runner.executor.client.nthreads()) == 2
        dask = _validate(runner)
        pid = runner.executor.map(die_once, [str(tmp_path / "marker")])[0]
        assert isinstance(pid, int)  # the task that killed its worker ran again on a new one
    assert _without_times(serial.records) == _without_times(pool.records) == _without_times(dask.records)
    assert all("error" not in r for r in serial.records)
    # and the same cached numbers: the same keys, the same entries but for the seconds spent
    cached = {}
    for name in ("serial", "pool", "dask"):
        entries = {}
        for path in sorted((tmp_path / name / "cases").glob("*/*.json")):
            result = json.loads(path.read_text())["result"]
            entries[path.name] = json.dumps(_without_times([result]))
        cached[name] = entries
    assert len(cached["serial"]) == 2 and cached["serial"] == cached["pool"] == cached["dask"]


def test_roundtrip_is_what_the_cache_returns(tmp_path):
    cache = ResultCache(tmp_path)
    value = square(3)
    cache.put("k" * 64, value)
    hit, back = cache.get("k" * 64)
    assert hit
    rt = roundtrip(value)
    assert back["y"] == rt["y"] and np.array_equal(back["arr"], rt["arr"])


# ----------------------------------------------------------------------------- command options
@pytest.mark.parametrize(
    "argv, message",
    [
        (["--executor", "spark"], "unknown executor 'spark'"),
        (["--executor", "dask://no-port"], "HOST:PORT"),
        (["--workers", "0"], "--workers must be at least 1"),
        (["--workers", "-3"], "--workers must be at least 1, got -3"),
        (["--workers", "1e23"], "--workers must be a whole number of processes from 1 to 1024, got '1e23'"),
        (["--workers", "2.5"], "got '2.5'"),
        (["--workers", "inf"], "got 'inf'"),
        (["--workers", "9" * 5000], "from 1 to 1024"),
        (["--workers", "1025"], "--workers must be at most 1024, got 1025"),
        (["--workers", str(10**11)], "--workers must be at most 1024"),
    ],
)
def test_commands_reject_a_bad_executor_with_exit_2(argv, message, capsys, tmp_path):
    from riders.cli.compare import main as compare
    from riders.cli.evaluate_ppo import main as evaluate
    from riders.cli.reproduce import main as reproduce
    from riders.cli.validate import main as validate

    for main in (validate, compare, reproduce, evaluate):
        with pytest.raises(SystemExit) as exit_info:
            main([*argv, "--cache", str(tmp_path)])
        assert exit_info.value.code == 2
        err = capsys.readouterr().err
        assert message in err and "Traceback" not in err
        assert err.startswith("usage:")  # a usage error, before any work


def test_workers_in_range_parse_and_the_runner_bounds_them_too():
    from riders.experiments import MAX_WORKERS, parse_workers

    assert parse_workers("1") == 1 and parse_workers(" 16 ") == 16 and parse_workers("1024") == MAX_WORKERS
    for bad in (0, 1025, 10**23, 2.5, True):
        with pytest.raises(ExecutorError, match="whole number from 1 to 1024"):
            Runner("local", workers=bad)


def test_commands_reject_a_cache_folder_that_is_not_writable(capsys, tmp_path):
    from riders.cli.reproduce import main as reproduce
    from riders.cli.validate import main as validate

    blocker = tmp_path / "plain-file"
    blocker.write_text("")
    for main in (validate, reproduce):
        with pytest.raises(SystemExit) as exit_info:
            main(["--cache", str(blocker / "cache")])
        assert exit_info.value.code == 2
        err = capsys.readouterr().err
        assert "--cache" in err and "plain-file" in err and "not writable" in err


@pytest.mark.slow
def test_validate_with_an_unreachable_scheduler_exits_2(capsys):
    pytest.importorskip("distributed")
    from riders.cli.validate import main as validate

    port = _free_port()
    code = validate(["--cases", "table3-252", "--seeds", "0", "--executor", f"dask://127.0.0.1:{port}",
                     "--no-cache", "--no-progress"])  # fmt: skip
    assert code == 2
    assert f"could not reach the Dask scheduler at tcp://127.0.0.1:{port}" in capsys.readouterr().err


def test_ppo_evaluation_by_speed_cases_equals_one_batch(tmp_path):
    from riders.studies.heldout import evaluate_ppo, evaluate_rider, load_ppo_rider

    whole = evaluate_rider(load_ppo_rider("pretrained", None), [2.2, 6.1], 3, 2.0, 7)
    with Runner("local", workers=2, cache=tmp_path, progress=False) as runner:
        cases = evaluate_ppo("pretrained", [2.2, 6.1], 3, 2.0, 7, runner=runner)
        assert runner.computed == 2
        again = evaluate_ppo("pretrained", [2.2, 6.1], 3, 2.0, 7, runner=runner)
        assert runner.reused == 2
    for name in ("speed", "seed", "survived", "time", "rms_phi", "rms_delta", "rms_torque", "peak_torque"):
        assert np.array_equal(getattr(whole, name), getattr(cases, name)), name
        assert np.array_equal(getattr(cases, name), getattr(again, name)), name


def test_task_labels_are_derived_from_the_function():
    assert task_label(run_case_job) == "riders.studies.validation.run_case_job"
    assert case_inputs(CASES[0], 0, {}, 12.0, 0.7, None)["task"] == task_label(run_case_job)
    assert task_label(functools.partial(run_case_job)) == task_label(run_case_job)
    assert task_label(Runner.run) == "riders.experiments.Runner.run"
    with pytest.raises(ValueError, match="module level"):
        task_label(lambda job: job)
    with pytest.raises(TypeError, match="module and a qualified name"):
        task_label(3)  # type: ignore[arg-type]
    # no hand-written label is left in the package: each goes stale on a rename
    root = ROOT / "riders"
    written = [
        f"{p.relative_to(root)}:{i}"
        for p in sorted(root.rglob("*.py"))
        for i, line in enumerate(p.read_text().splitlines(), 1)
        if re.search(r"[\"']task[\"']\s*:\s*[\"']", line)
    ]
    assert not written, written
