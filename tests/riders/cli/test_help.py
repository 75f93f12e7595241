"""The commands' help and messages name what an installed user has: the console command, the extra.

``python eval/identify.py --help`` and ``bikegym-identify --help`` print the same ``usage:`` line
(the console command's name); no help text sends an installed user to a checkout's paths as if
they were there; the install hints name the package's extra.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path

import pytest

from riders.cli import install_hint, is_checkout
from tests.helpers import ROOT, SCRIPTS, entry_parser


def _all_text(parser: argparse.ArgumentParser) -> str:
    parsers = [parser] + [
        sub
        for action in parser._actions
        if isinstance(action, argparse._SubParsersAction)
        for sub in action.choices.values()
    ]
    parts = []
    for p in parsers:
        parts += [p.description or "", p.epilog or ""]
        parts += [a.help or "" for a in p._actions if a.help is not argparse.SUPPRESS]
    return "\n".join(parts)


@pytest.mark.parametrize("name", sorted(SCRIPTS))
def test_every_parser_is_named_after_its_console_command(name, monkeypatch):
    parser = entry_parser(name, monkeypatch)
    assert parser.prog == name
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                assert sub.prog.startswith(name + " "), sub.prog


@pytest.mark.parametrize("name", sorted(SCRIPTS))
def test_help_runs_the_console_commands_not_the_repository_scripts(name, monkeypatch):
    text = _all_text(entry_parser(name, monkeypatch))
    for script in ("python eval/", "python train/", "python -m riders.cli", "eval/reproduce.py"):
        assert script not in text, f"{name}: --help names {script!r}"
    assert ":mod:" not in text and "``" not in text, f"{name}: reST in --help"
    # a checkout path is named only as the source repository's
    for line in text.splitlines():
        if "train/ppo.yaml" in line or "train/ppo_search.yaml" in line:
            assert "source repository" in line or "source repository" in text, f"{name}: {line}"


def test_the_wrapper_script_prints_the_same_usage_as_the_command():
    proc = subprocess.run(
        [sys.executable, str(ROOT / "eval" / "identify.py"), "--help"],
        capture_output=True, text=True, timeout=120, cwd=ROOT, env=dict(os.environ, PYTHONPATH=str(ROOT)),
    )  # fmt: skip
    assert proc.returncode == 0 and proc.stdout.startswith("usage: bikegym-identify "), proc.stdout[:200]


def test_the_install_hint_names_the_packages_extra(tmp_path):
    assert install_hint("rl", root=tmp_path) == 'pip install "bikegym[rl]"'  # an installed package
    (tmp_path / "pyproject.toml").write_text('[project]\nname = "bikegym"\n')
    hint = install_hint("rl,tune", root=tmp_path)
    assert hint.startswith('pip install "bikegym[rl,tune]"') and 'pip install -e ".[rl,tune]"' in hint
    assert str(tmp_path) in hint
    assert is_checkout(ROOT)  # the tests run from the checkout


def test_training_without_torch_names_the_extra(monkeypatch, capsys, tmp_path):
    import builtins

    real_import = builtins.__import__

    def no_torch(name, *args, **kwargs):
        if name in ("torch", "stable_baselines3"):
            raise ImportError(f"No module named {name!r}", name=name)
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_torch)
    from riders.cli.train_ppo import main

    assert main(["--out", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err
    assert 'pip install "bikegym[rl]"' in err and len(err.strip().splitlines()) == 1, err


def test_the_nonlinear_figure_defaults_to_out(monkeypatch):
    parser = entry_parser("bikegym-nonlinear", monkeypatch)
    out = {a.dest: a for a in parser._actions}["out"]
    assert Path(out.default).parts[0] == "out" and "docs" not in str(out.default)
