"""The result cache does not trust what it reads, survives a full disk, and races a prune safely.

An entry that was edited (even into valid JSON), damaged, swapped for a link, folder, FIFO or
device, written by an older format, or built to exhaust the parser is a miss: the case is computed
again with a CacheWarning naming the entry, and the batch's results are those of a fresh run.
"""

from __future__ import annotations

import errno
import json
import multiprocessing as mp
import os
import random
import subprocess
import sys
import threading
import time
import warnings
from pathlib import Path

import pytest

from riders.experiments import CacheWarning, Runner
from riders.experiments import cache as cache_module
from riders.experiments.cache import (
    MAX_DEPTH,
    ResultCache,
    cache_entries,
    entry_bytes,
    entry_digest,
    json_depth,
    loads_bounded,
    prune_folder,
)
from tests.helpers import ROOT

CALLS: list = []


def gains(x):
    """A result like a row of the identification table."""
    CALLS.append(x)
    return {"run": x, "kphi_p": 99.999 + x, "delays": [0.1 * x, float("nan")], "ok": True}


INPUTS = [{"run": x} for x in range(3)]


def _runner(root: Path) -> Runner:
    return Runner("local", workers=1, cache=ResultCache(root, max_bytes=None), progress=False)


def _fresh(root: Path) -> list:
    """The batch with every entry present and trusted: all three read back, no warning."""
    CALLS.clear()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        out = _runner(root).run(gains, range(3), inputs=INPUTS)
    return out


def _entry(root: Path, x: int = 1) -> Path:
    cache = ResultCache(root, max_bytes=None)
    return cache.path(cache.key(INPUTS[x], roots=[gains.__module__]))


def _rerun_expecting(root: Path, match: str) -> list:
    """Run the batch again: entry 1 must be refused with a warning matching ``match`` and computed."""
    CALLS.clear()
    with pytest.warns(CacheWarning, match=match) as record:
        out = _runner(root).run(gains, range(3), inputs=INPUTS)
    assert CALLS == [1], CALLS  # only the refused entry, computed again
    assert any(str(_entry(root)) in str(w.message) for w in record), [str(w.message) for w in record]
    return out


@pytest.fixture
def filled(tmp_path):
    root = tmp_path / "c"
    CALLS.clear()
    first = _runner(root).run(gains, range(3), inputs=INPUTS)
    assert CALLS == [0, 1, 2]
    return root, json.dumps(first, default=str)


def _same(results, first_text):
    assert json.dumps(results, default=str) == first_text


# ----------------------------------------------------------------------------- edited entries
def test_an_edited_valid_entry_is_refused_by_its_digest(filled):
    root, first = filled
    path = _entry(root)
    text = path.read_text()
    assert '"kphi_p":100.999' in text
    path.write_text(text.replace('"kphi_p":100.999', '"kphi_p":101.0'))  # still valid JSON
    json.loads(path.read_text())
    _same(_rerun_expecting(root, "does not match its digest"), first)
    _same(_fresh(root), first)  # rewritten: trusted again


def test_reordered_keys_are_an_edit_too(filled):
    """A cached result's dicts come back in the order they were written (tables iterate them)."""
    root, first = filled
    path = _entry(root)
    entry = json.loads(path.read_text())
    entry["result"] = dict(reversed(list(entry["result"].items())))
    path.write_text(json.dumps(entry))
    _same(_rerun_expecting(root, "does not match its digest"), first)


@pytest.mark.parametrize(
    "edit, match",
    [
        (lambda t: t.replace('"kphi_p":100.999', '"kphi_p":NaN'), "NaN"),
        (lambda t: t.replace('"kphi_p":100.999', '"kphi_p":-Infinity'), "Infinity"),
        (lambda t: t.replace('"kphi_p":100.999', '"kphi_p":1e400'), "does not match its digest"),
        (lambda t: t.replace('"kphi_p":100.999', '"kphi_p": 100.999'), "does not match its digest"),
        (lambda t: t[: len(t) // 2], "corrupt"),
        (lambda t: "[" * 100_000 + "]" * 100_000, "levels deep"),
        (lambda t: '{"a":' * 50_000 + "1" + "}" * 50_000, "levels deep"),
        (lambda t: "[1, 2]", "not an entry"),
    ],
    ids=["nan", "infinity", "overflow", "whitespace", "truncated", "deep-list", "deep-dict", "a-list"],
)
def test_damaged_entries_are_misses_with_a_warning(filled, edit, match):
    root, first = filled
    path = _entry(root)
    path.write_text(edit(path.read_text()))
    _same(_rerun_expecting(root, match), first)


def test_undecodable_bytes_are_a_miss_not_an_error(filled):
    root, first = filled
    path = _entry(root)
    path.write_bytes(path.read_bytes().replace(b'"ok"', b'"o\xff"'))
    _same(_rerun_expecting(root, "not UTF-8"), first)
    path.write_bytes(b"\xff")
    _same(_rerun_expecting(root, "not UTF-8"), first)


def test_an_entry_with_a_forged_digest_but_a_tag_the_encoder_never_writes(filled):
    root, first = filled
    path = _entry(root)
    entry = json.loads(path.read_text())
    entry["result"]["kphi_p"] = {"__float__": "100.999"}  # decode used to give 100.999
    path.write_bytes(entry_bytes(entry))  # with a digest that matches: a forgery
    assert json.loads(path.read_text())["digest"] == entry_digest(entry)
    _same(_rerun_expecting(root, "only 'nan', 'inf'"), first)


def test_an_entry_of_the_old_format_is_recomputed_once(filled):
    root, first = filled
    for x in (1, 2):
        path = _entry(root, x)
        entry = json.loads(path.read_text())
        del entry["digest"]
        entry["format"] = 1
        path.write_text(json.dumps(entry))
    CALLS.clear()
    with pytest.warns(CacheWarning, match="older bikegym") as record:
        runner = _runner(root)
        _same(runner.run(gains, range(3), inputs=INPUTS), first)
    assert CALLS == [1, 2] and len(record) == 1  # one warning for all of them
    assert runner.cache.stale == 2 and "2 older entries recomputed" in runner.cache.stats()
    _same(_fresh(root), first)


# ----------------------------------------------------------------------- not a regular file
def test_a_symlinked_entry_is_not_followed(filled, tmp_path):
    root, first = filled
    path = _entry(root)
    outside = tmp_path / "elsewhere.json"
    outside.write_text(path.read_text())  # a valid entry, even: still not trusted through a link
    path.unlink()
    path.symlink_to(outside)
    _same(_rerun_expecting(root, "symbolic link"), first)
    assert outside.read_text().startswith("{")  # the link's target is left alone
    assert not path.is_symlink() and path.is_file()  # the entry is a file again
    _same(_fresh(root), first)


def test_a_folder_in_place_of_an_entry(filled):
    root, first = filled
    path = _entry(root)
    path.unlink()
    path.mkdir()
    (path / "inside").write_text("x")
    CALLS.clear()
    with pytest.warns(CacheWarning, match="is a folder") as record:
        _same(_runner(root).run(gains, range(3), inputs=INPUTS), first)
    assert CALLS == [1]
    assert len(record) == 1, [str(w.message) for w in record]  # not warned again when it is not stored
    assert (path / "inside").read_text() == "x"  # nothing of someone else's is removed
    assert path not in {p for _, _, p in cache_entries(root)}


def test_a_fifo_in_place_of_an_entry_does_not_hang(filled):
    if not hasattr(os, "mkfifo"):
        pytest.skip("no FIFOs here")
    root, first = filled
    path = _entry(root)
    path.unlink()
    os.mkfifo(path)
    t0 = time.perf_counter()
    _same(_rerun_expecting(root, "FIFO"), first)
    assert time.perf_counter() - t0 < 30


def test_a_device_in_place_of_an_entry(filled):
    root, first = filled
    path = _entry(root)
    path.unlink()
    try:
        os.mknod(path, 0o600 | __import__("stat").S_IFCHR, os.makedev(1, 3))  # /dev/null's numbers
    except (PermissionError, AttributeError, OSError):
        path.symlink_to("/dev/zero")  # not allowed to make a device: a link to one
        _same(_rerun_expecting(root, "symbolic link"), first)
        return
    _same(_rerun_expecting(root, "a device"), first)


def _depth(obj) -> int:
    if isinstance(obj, list | dict):
        return 1 + max(map(_depth, obj.values() if isinstance(obj, dict) else obj), default=0)
    return 0


def test_json_depth_counts_brackets_outside_strings_only():
    rng = random.Random(0)
    pieces = ['"', "\\", "[", "]", "{", "}", "a", "\u00e9", "\n", "\\\\"]

    def text():
        return "".join(rng.choice(pieces) for _ in range(rng.randint(0, 6)))

    def draw(level):
        r = rng.random()
        if level > 6 or r < 0.3:
            return text()
        if r < 0.65:
            return [draw(level + 1) for _ in range(rng.randint(0, 3))]
        return {text() + str(i): draw(level + 1) for i in range(rng.randint(0, 3))}

    for _ in range(2000):
        obj = draw(0)
        for ascii_only in (True, False):
            assert json_depth(json.dumps(obj, ensure_ascii=ascii_only).encode()) == _depth(obj)


def test_loads_bounded_and_json_depth():
    assert json_depth(b'{"a": "[[[[", "b": [[1], {"c": "\\"]]"}]}') == 3
    assert loads_bounded(b'{"a": [1, 2.5]}', 2) == {"a": [1, 2.5]}
    with pytest.raises(ValueError, match="levels deep"):
        loads_bounded(b"[" * (MAX_DEPTH + 1) + b"]" * (MAX_DEPTH + 1), MAX_DEPTH)
    with pytest.raises(ValueError, match="NaN"):
        loads_bounded(b"[NaN]", 5)


def test_a_result_too_deep_to_read_back_is_not_stored(tmp_path):
    deep: list = []
    for _ in range(MAX_DEPTH + 5):
        deep = [deep]
    cache = ResultCache(tmp_path, max_bytes=None)
    with pytest.warns(CacheWarning, match="not stored"):
        assert cache.put("a" * 64, deep) is False
    assert cache.get("a" * 64) == (False, None) and cache.unstored == 1


# ------------------------------------------------------------------------ a failing disk
@pytest.mark.parametrize("code", [errno.ENOSPC, errno.EROFS])
def test_a_full_or_read_only_disk_mid_run_computes_without_storing(tmp_path, monkeypatch, code):
    runner = _runner(tmp_path / "c")

    def full(path, data):
        raise OSError(code, os.strerror(code), str(path))

    monkeypatch.setattr(cache_module, "write_bytes_atomic", full)
    CALLS.clear()
    with pytest.warns(CacheWarning, match="computed and not stored") as record:
        results = runner.run(gains, range(3), inputs=INPUTS)
    assert CALLS == [0, 1, 2] and len(record) == 1
    assert [r["run"] for r in results] == [0, 1, 2]
    assert runner.cache.unstored == 3 and "3 not stored" in runner.cache.stats()
    runner.close()  # nothing written: nothing to prune, no error


def test_a_file_size_limit_mid_run_is_a_warning_not_an_error(tmp_path):
    """A real write error (EFBIG from a file size limit) in a fresh interpreter."""
    resource = pytest.importorskip("resource")
    if not hasattr(resource, "RLIMIT_FSIZE"):
        pytest.skip("no file size limit here")
    script = f"""
import resource, signal, warnings
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
from riders.experiments import Runner, ResultCache
from tests.riders.experiments.test_cache_trust import gains, INPUTS
cache = ResultCache({str(tmp_path / "c")!r}, max_bytes=None)
resource.setrlimit(resource.RLIMIT_FSIZE, (50, 50))
with warnings.catch_warnings(record=True) as w:
    warnings.simplefilter("always")
    with Runner("local", workers=1, cache=cache, progress=False) as runner:
        out = runner.run(gains, range(3), inputs=INPUTS)
print([r["run"] for r in out], cache.unstored, len(w), str(w[0].message))
"""
    proc = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=120,
        cwd=ROOT,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("[0, 1, 2] 3 1 cannot write the cache entry"), proc.stdout
    assert "computed and not stored" in proc.stdout


# --------------------------------------------------------------------------- put vs prune
def _put_many(root: str, start: int, seconds: float, errors: list) -> int:
    try:
        cache = ResultCache(root, max_bytes=None)  # several at once on one folder, too
    except BaseException as exc:
        errors.append(repr(exc))
        return 0
    n = 0
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        key = f"{(start + n) % 4096:03x}".ljust(64, "0")  # few shards: often emptied and refilled
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("error")
                assert cache.put(key, {"n": n, "pad": "." * 200})
                cache.get(key)
        except BaseException as exc:  # the test fails on any
            errors.append(repr(exc))
        n += 1
    return n


def _prune_loop(root: str, seconds: float, errors: list) -> None:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        try:
            prune_folder(root, 0)
        except BaseException as exc:
            errors.append(repr(exc))


def test_puts_racing_prunes_in_threads(tmp_path):
    root = str(tmp_path / "c")
    ResultCache(root)
    errors: list = []
    threads = [threading.Thread(target=_put_many, args=(root, 1000 * i, 3.0, errors)) for i in range(3)]
    threads += [threading.Thread(target=_prune_loop, args=(root, 3.0, errors)) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(30)
    assert not any(t.is_alive() for t in threads)
    assert errors == []


def _prune_process(root: str, seconds: float) -> int:
    errors: list = []
    _prune_loop(root, seconds, errors)
    if errors:
        print(errors[:3], file=sys.stderr)
    return len(errors)


def test_puts_racing_a_prune_in_another_process(tmp_path):
    root = str(tmp_path / "c")
    ResultCache(root)
    ctx = mp.get_context("spawn")
    with ctx.Pool(1) as pool:
        pruning = pool.apply_async(_prune_process, (root, 4.0))
        time.sleep(0.5)  # the other process started and pruning
        errors: list = []
        n = _put_many(root, 0, 3.0, errors)
        assert pruning.get(timeout=60) == 0
    assert errors == [] and n > 100


def test_arrays_come_back_exactly_whatever_their_dtype(tmp_path):
    import numpy as np

    arrays = {
        "f8": np.array([[0.1, -0.0], [1e-300, np.pi]]),
        "nan": np.array([1.0, np.nan, np.inf, -np.inf]),
        "f4": np.array([0.1, 2.5], dtype=np.float32),
        "c16": np.array([1 + 2j, -3.5j, complex(np.nan, 1)]),
        "c8": np.array([0.1 + 0.2j], dtype=np.complex64),
        "i8": np.array([-(2**63), 2**63 - 1]),
        "u8": np.array([2**64 - 1, 0], dtype=np.uint64),
        "i1": np.array([-128, 127], dtype=np.int8),
        "b": np.array([[True, False]]),
        "empty": np.zeros((0, 3)),
        "empty-c": np.zeros(0, dtype=complex),
        "scalar": np.array(7.25),
    }
    cache = ResultCache(tmp_path, max_bytes=None)
    cache.put("c" * 64, arrays)
    hit, back = cache.get("c" * 64)
    assert hit
    for name, a in arrays.items():
        b = back[name]
        assert b.dtype == a.dtype and b.shape == a.shape, name
        assert a.tobytes() == b.tobytes() or np.array_equal(a, b, equal_nan=True), name
        assert np.array_equal(np.signbit(a.real), np.signbit(b.real)), name
