"""The result cache's size limit (least recently used entries pruned) and the bikegym-cache command."""

from __future__ import annotations

import os

import pytest

from riders.cli.manage_cache import main
from riders.experiments import Runner
from riders.experiments.cache import (
    DEFAULT_MAX_BYTES,
    CacheError,
    ResultCache,
    cache_entries,
    default_max_bytes,
    is_cache_folder,
    parse_size,
)


def echo(x):
    return {"x": x, "pad": "." * 1000}  # about 1.1 kB per entry


def _age(cache: ResultCache, inputs) -> None:
    """Set the entries of ``inputs`` back in time (oldest first), as if used long ago."""
    for k, inp in enumerate(inputs):
        t = 1_000_000_000 + k  # distinct, ordered, far in the past
        os.utime(cache.path(cache.key(inp, roots=[echo.__module__])), (t, t))


@pytest.mark.parametrize(
    "text, expected",
    [("123", 123), ("0", 0), ("2k", 2048), ("1.5M", 3 << 19), ("1GiB", 1 << 30), ("3 MB", 3_000_000)],
)
def test_parse_size(text, expected):
    assert parse_size(text) == expected


@pytest.mark.parametrize("text", ["-1", "-2M", "lots", "1 parsec", "", "1e9"])
def test_parse_size_refuses_what_is_not_a_size(text):
    with pytest.raises(ValueError, match="size"):
        parse_size(text)


def test_the_limit_comes_from_the_environment(monkeypatch):
    monkeypatch.delenv("BIKEGYM_CACHE_MAX_BYTES", raising=False)
    assert default_max_bytes() == DEFAULT_MAX_BYTES == 1 << 30
    for off in ("0", "none", "NONE"):
        monkeypatch.setenv("BIKEGYM_CACHE_MAX_BYTES", off)
        assert default_max_bytes() is None
    monkeypatch.setenv("BIKEGYM_CACHE_MAX_BYTES", "20k")
    assert default_max_bytes() == 20480
    monkeypatch.setenv("BIKEGYM_CACHE_MAX_BYTES", "big")
    with pytest.raises(CacheError, match="BIKEGYM_CACHE_MAX_BYTES='big'"):
        default_max_bytes()


def test_least_recently_used_entries_are_pruned_never_this_runs(tmp_path):
    root = tmp_path / "c"
    first = [{"x": i} for i in range(6)]
    runner = Runner("local", workers=1, cache=ResultCache(root, max_bytes=None), progress=False)
    runner.run(echo, range(6), inputs=first)
    size = cache_entries(root)[0][1]
    _age(runner.cache, first)  # entry 0 the least recently used ... entry 5 the most
    # a new run, limit of 4 entries: reads entry 5 (refreshing it), writes 2 new ones
    cache = ResultCache(root, max_bytes=4 * size + size // 2)
    runner = Runner("local", workers=1, cache=cache, progress=False)
    runner.run(echo, [5, 6, 7], inputs=[{"x": 5}, {"x": 6}, {"x": 7}])
    assert len(cache_entries(root)) == 8  # pruned when the runner closes (a command's end)
    runner.close()
    left = {p.name for _, _, p in cache_entries(root)}
    keys = {i: cache.path(cache.key({"x": i}, roots=[echo.__module__])).name for i in range(8)}
    assert left == {keys[i] for i in (4, 5, 6, 7)}  # 0-3 were the least recently used
    assert cache.pruned == 4
    # a run whose own entries exceed the limit keeps them all (and leaves the folder above it)
    small = ResultCache(root, max_bytes=size)
    with Runner("local", workers=1, cache=small, progress=False) as runner:
        runner.run(echo, [8, 9], inputs=[{"x": 8}, {"x": 9}])
    left = {p.name for _, _, p in cache_entries(root)}
    assert {small.path(small.key({"x": i}, roots=[echo.__module__])).name for i in (8, 9)} == left


def test_a_hit_refreshes_the_entry(tmp_path):
    cache = ResultCache(tmp_path, max_bytes=None)
    key = cache.key({"x": 1})
    cache.put(key, 1)
    os.utime(cache.path(key), (1_000_000_000, 1_000_000_000))
    assert ResultCache(tmp_path).get(key) == (True, 1)
    assert cache.path(key).stat().st_mtime > 1_000_000_000 + 3600


def test_command_info_prune_clear(tmp_path, capsys):
    root = tmp_path / "c"
    runner = Runner("local", workers=1, cache=ResultCache(root, max_bytes=None), progress=False)
    runner.run(echo, range(5), inputs=[{"x": i} for i in range(5)])
    (root / "report-timings.json").write_text("{}")
    assert is_cache_folder(root)
    assert main(["--cache", str(root)]) == 0
    out = capsys.readouterr().out
    assert "5 entries" in out and str(root) in out and "cases/: 5 entries" in out
    size = cache_entries(root)[0][1]
    assert main(["--cache", str(root), "--prune", str(2 * size)]) == 0
    assert "removed 3 entries" in capsys.readouterr().out
    assert len(cache_entries(root)) == 2
    assert main(["--cache", str(root), "--clear"]) == 0
    assert "removed 2 entries" in capsys.readouterr().out
    assert cache_entries(root) == [] and not (root / "report-timings.json").exists()
    assert (root / "CACHEDIR.TAG").exists()  # still a cache folder, and still recognised as one
    assert main(["--cache", str(root), "--info"]) == 0


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--prune", "-1"], "a size must be >= 0"),
        (["--prune", "huge"], "expected a size in bytes"),
        (["--info", "--clear"], "not allowed with"),
        (["--cache", "{tmp}/missing", "--info"], "no such folder"),
        (["--cache", "{tmp}/home", "--clear"], "is not a bikegym result cache"),
    ],
)
def test_command_bad_input_is_one_line_and_exit_2(argv, message, tmp_path, capsys):
    home = tmp_path / "home"
    home.mkdir()
    (home / "thesis.tex").write_text("precious")
    argv = [a.format(tmp=tmp_path) for a in argv]
    if "--cache" not in argv:
        argv = ["--cache", str(tmp_path / "c"), *argv]
        ResultCache(tmp_path / "c")
    with pytest.raises(SystemExit) as exc:
        main(argv)
    err = capsys.readouterr().err
    assert exc.value.code == 2 and message in err
    assert len([line for line in err.splitlines() if not line.startswith(("usage", " "))]) == 1, err
    assert (home / "thesis.tex").read_text() == "precious"
