"""Constants the test modules share: the repository's paths, the tiny training budgets, the rl extra.

Import them by name (``from tests.helpers import PPO_YAML, TINY_TRAINING``); the fixtures and the
hooks that apply the ``rl`` and ``xdist_group`` markers are in ``tests/conftest.py``. The test
folders are packages (each has an ``__init__.py``), so that two modules may share a basename
(``tests/riders/identification/test_figures.py``, ``tests/riders/report/test_figures.py``) and
``tests.helpers`` imports from any of them.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import tomllib
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

#: The repository's root folder (the one holding ``pyproject.toml``).
ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = ROOT / "pyproject.toml"
#: The thin wrapper scripts that users run by path (``eval/*.py``, ``train/*.py``).
EVAL_DIR = ROOT / "eval"
TRAIN_DIR = ROOT / "train"

#: The training configurations the repository ships.
PPO_YAML = TRAIN_DIR / "ppo.yaml"
HUMANLIKE_YAML = TRAIN_DIR / "humanlike.yaml"
SEARCH_YAML = TRAIN_DIR / "ppo_search.yaml"
ZOO_YML = TRAIN_DIR / "zoo" / "ppo.yml"
HUMANLIKE_STUDY_SH = TRAIN_DIR / "humanlike_study.sh"


#: The console commands: entry point name -> ``module:function``.
SCRIPTS: dict[str, str] = tomllib.loads(PYPROJECT.read_text())["project"]["scripts"]


def entry_point(name: str) -> Callable[..., Any]:
    """The ``main`` function of the console command ``name`` (a key of :data:`SCRIPTS`)."""
    module, _, attr = SCRIPTS[name].partition(":")
    return getattr(importlib.import_module(module), attr)


class ParserCaught(Exception):
    """Raised in place of parsing the arguments: carries the parser that was about to parse."""

    def __init__(self, parser: argparse.ArgumentParser) -> None:
        self.parser = parser


def entry_parser(name: str, monkeypatch: Any) -> argparse.ArgumentParser:
    """The ArgumentParser the console command ``name`` builds (caught at its parse_args)."""

    def capture(self, *args, **kwargs):
        raise ParserCaught(self)

    monkeypatch.setattr(argparse.ArgumentParser, "parse_args", capture)
    monkeypatch.setattr(argparse.ArgumentParser, "parse_known_args", capture)
    try:
        entry_point(name)([])
    except ParserCaught as caught:
        return caught.parser
    raise AssertionError(f"{name} returned without parsing its arguments")


def importable(name: str) -> bool:
    """Whether ``import name`` would find the module (without importing it)."""
    try:
        return importlib.util.find_spec(name) is not None
    except (ImportError, ValueError):  # a broken install, or an import hook that refuses the name
        return False


#: The modules of the ``[rl]`` extra. Tests marked ``rl`` are skipped without them (conftest hook).
RL_EXTRA = ("torch", "stable_baselines3")
HAS_RL = all(importable(name) for name in RL_EXTRA)

#: The xdist group of the tests that read the 15 identified Table 3 riders (conftest's
#: ``table3_records``): ``--dist loadgroup`` runs them on one worker, so they are identified once.
TABLE3_VALIDATION_GROUP = "table3-validation"

# --------------------------------------------------------------------------- tiny training budgets
# ``section.key=value`` overrides of the shipped configs that make a training run take seconds.
# The four budgets differ on purpose: each is the smallest that still shows what its tests check.
# All share 8 envs; the numbers the tests assert (checkpoint and evaluation steps) follow from them.

#: What the smoke run and the trial share: 8 envs of 64 steps, and at every 1024 steps one 2 s
#: evaluation episode at two speeds.
TINY_EVERY_1024 = [
    "env.num_envs=8",
    "ppo.n_steps=64",
    "ppo.batch_size=128",
    "ppo.n_epochs=2",
    "eval.freq=1024",
    "eval.episodes=1",
    "eval.duration=2.0",
    "eval.speeds=[2.5, 6.0]",
]

#: ``riders/rl/test_train_smoke.py``: one run of the training command, then a resume. 3000 steps
#: give one checkpoint before the end (``checkpoints/model_2048.zip``) and evaluations every 1024
#: steps, each at two speeds (the ``survival_2.5``, ``survival_6`` columns of evaluations.csv).
TINY_TRAINING = [
    "total_timesteps=3000",
    *TINY_EVERY_1024,
    "checkpoint.freq=2048",
]

#: ``riders/rl/test_tune.py``: one Optuna trial. 2048 steps report exactly two evaluations, at 1024
#: and 2048 steps (the pruner's and the journal's checks); a trial writes no checkpoints.
TINY_TRIAL = [
    "total_timesteps=2048",
    *TINY_EVERY_1024,
    "checkpoint.freq=0",
]

#: ``riders/rl/test_train_determinism.py``: three runs compared weight for weight, so the smallest
#: budget: 1024 steps (2 rollouts of 8 envs x 64 steps). The evaluation (every 512 steps, one 1 s
#: episode at 4 m/s) and the checkpoint (at 1024) still run, so the bits compared are those of a
#: run with them.
TINY_DETERMINISM = [
    "total_timesteps=1024",
    "env.num_envs=8",
    "ppo.n_steps=64",
    "ppo.batch_size=128",
    "ppo.n_epochs=2",
    "eval.freq=512",
    "eval.episodes=1",
    "eval.duration=1.0",
    "eval.speeds=[4.0]",
    "checkpoint.freq=1024",
]

#: ``riders/ppo/test_humanlike.py``: smoke runs of ``train/humanlike.yaml`` (a rider file with the
#: human constraints, not a rider that rides): 1024 steps of 4 s episodes, one epoch of 32-step
#: rollouts, no evaluation, no checkpoint.
TINY_HUMANLIKE = [
    "env.num_envs=8",
    "env.duration=4.0",
    "ppo.n_steps=32",
    "ppo.batch_size=128",
    "ppo.n_epochs=1",
    "eval.freq=0",
    "checkpoint.freq=0",
    "total_timesteps=1024",
]


def sets(overrides: list[str]) -> list[str]:
    """The command-line form of config overrides: ``["-s", o1, "-s", o2, ...]``."""
    return [arg for override in overrides for arg in ("-s", override)]


def random_batch_state(benchmark: Any, rng: np.random.Generator, n: int) -> tuple[np.ndarray, ...]:
    """Random states of ``n`` bicycles for comparing the batch kernels, and their inputs.

    Returns ``(Y, Q, T, w)``: the states (8, n) (roll and steer in +-0.3 rad, their rates in
    +-1 rad/s, rear wheel rates for 2 to 8 m/s), their pitch [rad] (n,), the steer torques in
    +-5 N m (n,) and the rear wheel rates in +-200 rad/s (n,), drawn from ``rng`` in that order.
    """
    Y = np.zeros((8, n))
    Y[0] = rng.uniform(-0.3, 0.3, n)
    Y[1] = rng.uniform(-0.3, 0.3, n)
    Y[2:4] = rng.uniform(-1, 1, (2, n))
    Y[7] = rng.uniform(2, 8, n) / benchmark.params.rR
    Q = np.array([benchmark.pitch(a, b) for a, b in zip(Y[0], Y[1], strict=True)])
    T = rng.uniform(-5, 5, n)
    w = rng.uniform(-200, 200, n)
    return Y, Q, T, w


def run_main(main: Callable[[list[str]], Any], capsys: Any, *argv: str) -> tuple[Any, str, str]:
    """Run a command's ``main(argv)``: its exit code (a :class:`SystemExit`'s too), stdout, stderr."""
    try:
        code = main(list(argv))
    except SystemExit as exc:
        code = exc.code
    out = capsys.readouterr()
    return code, out.out, out.err
