"""Crafted zoo run folders for ``bikegym-export-zoo``: each is one clear error, exit 2 (a fuzz campaign).

The exporter used to escape with a traceback on a pickle in ``policy.pth`` (UnpicklingError) and
on JSON or YAML values of the wrong type (TypeError, AttributeError). The run folders here are
written by hand (a model zip is a ``data`` JSON entry and a ``policy.pth`` state dict), so no
training is needed.
"""

from __future__ import annotations

import io
import json
import zipfile
from collections import OrderedDict

import pytest
import yaml

torch = pytest.importorskip("torch")

from riders.cli.export_zoo import main  # noqa: E402
from riders.rl.zoo import zoo_hyperparams  # noqa: E402
from tests.helpers import ROOT  # noqa: E402

ENV_DIR = "bikegym-Treadmill-v0"


def _state(hidden=(8, 8)):
    g = torch.Generator().manual_seed(0)
    state, width = {}, 8
    for i, h in enumerate(hidden):
        state[f"mlp_extractor.policy_net.{2 * i}.weight"] = torch.randn(h, width, generator=g) * 0.1
        state[f"mlp_extractor.policy_net.{2 * i}.bias"] = torch.zeros(h)
        width = h
    state["action_net.weight"] = torch.randn(1, width, generator=g) * 0.1
    state["action_net.bias"] = torch.zeros(1)
    state["log_std"] = torch.zeros(1)
    return state


def _model_zip(path, data=None, state=None, pth=None):
    buf = io.BytesIO()
    torch.save(_state() if state is None else state, buf)
    data = {"policy_kwargs": {"activation_fn": "<class 'torch.nn.modules.activation.Tanh'>"}, "num_timesteps": 64} if data is None else data  # fmt: skip
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("data", data if isinstance(data, str | bytes) else json.dumps(data))
        z.writestr("policy.pth", buf.getvalue() if pth is None else pth)
    return path


def _run(tmp_path, hp=None, args=None, **model):
    run = tmp_path / "run"
    (run / ENV_DIR).mkdir(parents=True, exist_ok=True)
    hp = zoo_hyperparams(ROOT / "train" / "zoo" / "ppo.yml") if hp is None else hp
    text = (
        hp
        if isinstance(hp, str)
        else yaml.dump(OrderedDict(sorted(hp.items())) if isinstance(hp, dict) else hp)
    )
    (run / ENV_DIR / "config.yml").write_text(text)
    if args is not None:
        (run / ENV_DIR / "args.yml").write_text(args if isinstance(args, str) else yaml.dump(args))
    _model_zip(run / f"{ENV_DIR}.zip", **model)
    return run


def _export(capsys, run, *extra):
    code = main(["export", str(run), *extra])
    captured = capsys.readouterr()
    return code, captured.err


def test_a_hand_written_run_exports(tmp_path, capsys):
    code, err = _export(capsys, _run(tmp_path, args={"seed": 3}))
    assert code == 0, err
    from riders.ppo import PPORider

    assert PPORider.load(tmp_path / "run" / "rider.npz").meta["num_timesteps"] == 64


class _Evil:
    def __reduce__(self):
        return (print, ("this ran",))


def _pickle(obj):
    import pickle

    return pickle.dumps(obj)


HP = zoo_hyperparams(ROOT / "train" / "zoo" / "ppo.yml")


@pytest.mark.parametrize(
    ("make", "needle"),
    [
        (dict(pth=_pickle(_Evil())), "not a Stable-Baselines3 model zip"),
        (dict(pth=_pickle([1, 2, 3])), "not a Stable-Baselines3 model zip"),
        (dict(state=[torch.zeros(1)]), "not a state dict"),
        (dict(pth=b"\x80\x04garbage"), "not a Stable-Baselines3 model zip"),
        (dict(state={**_state(), "log_std": 5}), "not tensors"),
        (dict(state={1: torch.zeros(1)}), "not a state dict"),
        (dict(state={**_state(), "mlp_extractor.policy_net.x.weight": torch.zeros(1)}), "not an MlpPolicy"),
        (dict(state={**_state(), "mlp_extractor.policy_net.0.weight": torch.zeros(8)}), "expected (out, in)"),
        (
            dict(state={**_state(), "log_std": torch.zeros(1, dtype=torch.complex64)}),
            "not real floating-point",
        ),
        (dict(data=[1, 2]), "'data' is not a JSON object"),
        (dict(data="{not json"), "not a Stable-Baselines3 model zip"),
        (dict(data={"policy_kwargs": {}, "num_timesteps": "many"}), "num_timesteps must be"),
        (dict(data={"policy_kwargs": {}, "num_timesteps": [1]}), "num_timesteps must be"),
        (dict(hp={**HP, "env_kwargs": 5}), "env_kwargs must be a mapping"),
        (dict(hp={**HP, "policy_kwargs": [1]}), "policy_kwargs must be a mapping"),
        (dict(hp={**HP, "policy_kwargs": {"net_arch": 5}}), "net_arch must be a list"),
        (dict(hp={**HP, "policy_kwargs": {"net_arch": {"pi": "wide"}}}), "net_arch must be a list"),
        (dict(hp={**HP, "n_timesteps": "abc"}), "n_timesteps must be a number"),
        (dict(hp={**HP, "n_timesteps": [1]}), "n_timesteps must be a number"),
        (dict(hp={**HP, "n_envs": {"a": 1}}), "n_envs must be a number"),
        (dict(hp={**HP, "learning_rate": [1]}), "learning_rate must be a number"),
        (dict(hp={**HP, "env_kwargs": {**HP["env_kwargs"], "dt": "fast"}}), "env_kwargs.dt"),
        (dict(hp={**HP, "env_kwargs": {**HP["env_kwargs"], "max_episode_steps": [3]}}), "max_episode_steps"),
        (
            dict(hp={**HP, "env_wrapper": [{"riders.rl.wrappers.ScaledActionEnv": 5}]}),
            "kwargs must be a mapping",
        ),
        (dict(hp={**HP, "env_wrapper": [[1]]}), "cannot be described"),
        (dict(hp="!!python/object/apply:collections.OrderedDict 5\n"), "YAML"),
        (dict(hp="!!python/object/apply:collections.OrderedDict [[1, 2, 3]]\n"), "not a zoo YAML file"),
        (dict(hp="[" * 5000), "YAML"),
        (dict(args={"seed": "x"}), "seed"),
        (dict(args={"seed": [1]}), "seed"),
    ],
)
def test_a_crafted_run_is_one_clear_error(tmp_path, capsys, make, needle):
    run = _run(tmp_path, **make)
    code, err = _export(capsys, run)
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and needle in lines[0], err
    assert "this ran" not in capsys.readouterr().out


def test_out_must_not_be_a_folder(tmp_path, capsys):
    run = _run(tmp_path)
    code, err = _export(capsys, run, "--out", str(tmp_path))
    assert code == 2 and "is a folder" in err
