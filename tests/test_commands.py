"""The commands: every ``[project.scripts]`` entry point, its thin wrapper script, and its --help."""

from __future__ import annotations

import importlib
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]
# the repository scripts that wrap an entry point: path -> entry point
WRAPPERS = {
    "eval/identify.py": "bikegym-identify",
    "eval/validate.py": "bikegym-validate",
    "eval/compare.py": "bikegym-compare",
    "eval/reproduce.py": "bikegym-reproduce",
    "train/ppo.py": "bikegym-train-ppo",
    "train/tune.py": "bikegym-tune-ppo",
}


def _entry(name: str):
    module, _, attr = SCRIPTS[name].partition(":")
    return getattr(importlib.import_module(module), attr)


def _help(name: str, capsys) -> str:
    with pytest.raises(SystemExit) as exc:
        _entry(name)(["--help"])
    assert exc.value.code == 0
    return capsys.readouterr().out


@pytest.mark.parametrize("name", sorted(SCRIPTS))
def test_every_entry_point_is_a_main_that_answers_help(name, capsys):
    assert callable(_entry(name))
    assert "usage:" in _help(name, capsys)


def test_every_command_script_is_a_wrapper_of_an_entry_point():
    commands = sorted(str(p.relative_to(ROOT)) for d in ("eval", "train") for p in (ROOT / d).glob("*.py"))
    assert commands == sorted(WRAPPERS)
    for path, name in WRAPPERS.items():
        module = SCRIPTS[name].partition(":")[0]
        text = (ROOT / path).read_text()
        assert f"from {module} import main" in text and len(text.splitlines()) < 15, path


@pytest.mark.parametrize("path", sorted(WRAPPERS))
def test_the_wrapper_scripts_run_by_path(path):
    proc = subprocess.run(
        [sys.executable, str(ROOT / path), "--help"],
        capture_output=True, text=True, timeout=120, cwd=ROOT, env=dict(os.environ, PYTHONPATH=str(ROOT)),
    )  # fmt: skip
    assert proc.returncode == 0 and "usage:" in proc.stdout, proc.stderr
