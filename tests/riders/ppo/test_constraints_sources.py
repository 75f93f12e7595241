"""The ride-time package's constraints and their defaults (riders.ppo.constraints), and its boundary
with the training package: riders.ppo reads a training config's constraints without riders.rl.
"""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys

import pytest

from riders.neuromuscular import WC_DEFAULT, ZETA_DEFAULT
from riders.ppo import PRETRAINED_DIR, PPORider
from riders.ppo.constraints import (
    ENV_KWARG_DEFAULTS,
    LQR_COST_DEFAULTS,
    OPTION_DEFAULTS,
    constraints_of,
    read_config_section,
)
from riders.rl.config import (
    ConfigError,
    LQRCostSection,
    OptionsSection,
    TrainConfig,
    config_to_dict,
    load_config,
)
from tests.helpers import ROOT

CONFIGS = [
    ROOT / "train" / "ppo.yaml",
    ROOT / "train" / "humanlike.yaml",
    PRETRAINED_DIR / "config.yaml",
    PRETRAINED_DIR / "humanlike" / "config.yaml",
]


@pytest.mark.parametrize("path", CONFIGS, ids=lambda p: str(p.relative_to(ROOT)))
def test_the_ride_time_and_the_training_reading_of_a_config_give_the_same_constraints(path):
    via_training = constraints_of(config_to_dict(load_config(path)))
    ride_time = constraints_of(read_config_section(path))
    assert ride_time == via_training
    assert json.dumps(ride_time, sort_keys=True) == json.dumps(via_training, sort_keys=True)  # types too


def test_a_config_that_sets_nothing_has_the_default_constraints(tmp_path):
    path = tmp_path / "empty.yaml"
    path.write_text("bikegym/Treadmill-v0:\n  seed: 3\n")
    expected = constraints_of(config_to_dict(TrainConfig()))
    assert constraints_of(read_config_section(path)) == expected
    assert constraints_of({}) == expected
    assert expected["max_torque"] == ENV_KWARG_DEFAULTS["max_torque"]


def test_an_lqr_cost_section_gets_its_defaults_on_both_readings(tmp_path):
    path = tmp_path / "lqr.yaml"
    path.write_text("bikegym/Treadmill-v0:\n  options:\n    lqr_cost: {run_id: 252, R: 2}\n")
    via_training = constraints_of(config_to_dict(load_config(path)))
    ride_time = constraints_of(read_config_section(path))
    assert ride_time == via_training and ride_time["lqr_cost"]["scale"] == 1.0
    assert json.dumps(ride_time, sort_keys=True) == json.dumps(via_training, sort_keys=True)


def test_the_training_config_takes_its_defaults_from_the_ride_time_package():
    options = OptionsSection()
    assert [f.name for f in dataclasses.fields(OptionsSection)] == list(OPTION_DEFAULTS)
    for key, default in OPTION_DEFAULTS.items():
        assert getattr(options, key) == default, key
    assert options.wc == WC_DEFAULT and options.zeta == ZETA_DEFAULT
    assert [f.name for f in dataclasses.fields(LQRCostSection)] == list(LQR_COST_DEFAULTS)
    section = LQRCostSection(run_id=252)
    assert {k: getattr(section, k) for k in LQR_COST_DEFAULTS} == {**LQR_COST_DEFAULTS, "run_id": 252}


def test_a_train_config_and_its_plain_dict_give_the_same_constraints():
    config = load_config(CONFIGS[1])
    assert constraints_of(dataclasses.asdict(config)) == constraints_of(config_to_dict(config))
    PPORider.load(PRETRAINED_DIR / "humanlike", config=config)  # a TrainConfig
    PPORider.load(PRETRAINED_DIR / "humanlike", config=config_to_dict(config))  # its plain dict


def test_reading_a_config_file_names_what_is_wrong(tmp_path):
    with pytest.raises(FileNotFoundError, match="config file .*nothing.yaml' does not exist"):
        read_config_section(tmp_path / "nothing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("bikegym/Treadmill-v0: [unclosed\n")
    other = tmp_path / "other.yaml"
    other.write_text("CartPole-v1: {}\n")
    listed = tmp_path / "listed.yaml"
    listed.write_text("bikegym/Treadmill-v0: [1, 2]\n")
    for path, message in (
        (bad, "is not valid YAML"),
        (other, r"has no section for env id 'bikegym/Treadmill-v0' \(top-level keys: \['CartPole-v1'\]\)"),
        (listed, "the section 'bikegym/Treadmill-v0' must be a mapping"),
    ):
        with pytest.raises(ValueError, match=message):
            read_config_section(path)
        with pytest.raises(ConfigError, match=message):  # the training's reading, same message
            load_config(path)
        with pytest.raises(ValueError, match=message):
            PPORider.load(PRETRAINED_DIR / "humanlike", config=path)


def test_the_rider_checks_a_config_file_without_the_training_package():
    code = (
        "import sys\n"
        "from riders.ppo import PRETRAINED_DIR, PPORider\n"
        "PPORider.pretrained('humanlike')\n"  # checked against the config.yaml beside it
        "PPORider.load(PRETRAINED_DIR / 'humanlike', config='train/humanlike.yaml')\n"
        "loaded = sorted(m for m in sys.modules if m.startswith('riders.rl'))\n"
        "assert not loaded, loaded\n"
    )
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stdout + out.stderr
