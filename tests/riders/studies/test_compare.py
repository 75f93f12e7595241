"""The rider comparison (``eval/compare.py``) on a tiny budget, and the per-row rider construction."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from riders import paper
from riders.studies.comparison import (
    RIDER_KINDS,
    CompareSettings,
    format_table,
    make_rider,
    run_comparison,
    write_outputs,
)


def test_linearised_policy_of_a_nearly_linear_policy_is_its_gain():
    """Tiny hidden weights keep tanh linear (tanh'(0) = 1): the gain is scale * W1 W0 / obs_std."""
    from riders.ppo import PPORider
    from riders.studies.comparison import linearised_policy

    meta = {
        "dt": 0.02,
        "torque_scale": 10.0,
        "activation": "tanh",
        "n_layers": 2,
        "clip_obs": 10.0,
        "epsilon": 1e-8,
        "neuromuscular": None,
    }
    std = np.array([0.1, 0.1, 0.5, 1.0, 0.1, 0.25, 0.25, 1.6])
    w0 = np.zeros((3, 8))
    w0[0, 0], w0[1, 4] = 1e-3, -2e-3
    arrays = {"obs_mean": np.zeros(8), "obs_var": std**2 - 1e-8, "log_std": np.array([-1.0]),
              "w0": w0, "b0": np.zeros(3), "w1": np.array([[1.0, 1.0, 0.0]]), "b1": np.zeros(1)}  # fmt: skip
    lin = linearised_policy(PPORider(meta, arrays), 4.75)
    assert lin["phi"] == pytest.approx(10.0 * 1e-3 / 0.1, rel=1e-6)
    assert lin["psi"] == pytest.approx(-10.0 * 2e-3 / 0.1, rel=1e-6)
    assert lin["delta"] == pytest.approx(0.0, abs=1e-9)


def test_compare_settings_reject_bad_values():
    with pytest.raises(ValueError, match="run"):
        CompareSettings(runs=(999,))
    with pytest.raises(ValueError, match="riders must be some of"):
        CompareSettings(riders=("pid",))
    with pytest.raises(ValueError, match="episodes"):
        CompareSettings(episodes=0)
    with pytest.raises(ValueError, match="dt"):
        CompareSettings(dt=-1.0)


def test_stacked_riders_give_each_run_its_own_gains():
    """Row i of the batch is the rider of run i: the same torque as that rider alone."""
    from riders.identified import IdentifiedRider
    from riders.lqr import LQRRider

    runs, episodes = (250, 191), 2
    obs = np.zeros((4, 8))
    obs[:, 0] = 0.01  # a small lean
    obs[:, 7] = np.repeat([paper.RUN_SPEEDS[r] for r in runs], episodes)
    for kind, single in (
        ("identified", lambda r: IdentifiedRider.from_paper(r, dt=0.005)),
        ("lqr", lambda r: LQRRider(paper.table5_gains(r), dt=0.005)),
    ):
        stacked = make_rider(kind, runs, episodes, 0.005)
        riders = [single(r) for r in runs]
        for k in range(5):  # a few steps, so that the lag (if any) has responded
            torque = stacked.predict(obs, episode_start=np.full(4, k == 0))[0][:, 0]
            alone = [
                rider.predict(obs[2 * s], episode_start=[k == 0])[0][0] for s, rider in enumerate(riders)
            ]
            for s in range(len(runs)):
                assert_allclose(torque[2 * s : 2 * s + 2], alone[s], rtol=1e-6, atol=1e-12)
        assert abs(torque[0] - torque[2]) > 1e-3 * abs(torque[0])  # the runs' gains differ
    with pytest.raises(ValueError, match="unknown rider kind"):
        make_rider("pid", runs, 1, 0.005)


def _pulse_forces(kind: str, settings: CompareSettings, speeds, seed: int):
    """The seat-post force w [N] that each episode of the comparison's env (built as evaluate_rider
    builds it, same seeds) applies while ridden by the rider ``kind``, and a mask of the samples
    before the episode's first end."""
    from bikegym.envs.vector import TreadmillVectorEnv

    rider = make_rider(kind, settings.runs, settings.episodes, settings.dt, settings.ppo)
    n, steps = len(speeds), round(settings.duration / settings.dt)
    env = TreadmillVectorEnv(
        n, max_episode_steps=steps, autoreset_mode="NextStep", speed=(min(speeds), max(speeds)),
        dt=settings.dt, terminate_off_belt=settings.terminate_off_belt,
    )  # fmt: skip
    obs, _ = env.reset(seed=[seed + i for i in range(n)], options={"speed": np.asarray(speeds)})
    forces, live = [], []
    alive = np.ones(n, dtype=bool)
    start = np.ones(n, dtype=bool)
    for _ in range(steps):
        action, _ = rider.predict(obs, episode_start=start, deterministic=True)
        start[:] = False
        obs, _, terminated, truncated, info = env.step(np.asarray(action, dtype=np.float32).reshape(n, 1))
        forces.append(np.array(info.get("w", np.zeros(n))))
        live.append(alive.copy())
        alive &= ~(terminated | truncated)
    env.close()
    return np.array(forces), np.array(live)


@pytest.mark.slow
def test_quick_comparison_tables_every_rider_and_identifies_the_learned_one(tmp_path):
    # runs 252 and 253 share a speed (4.25 m/s): rows are per run, not per speed
    # 12 s: the first pulse comes 5.7-10.3 s after the start
    settings = CompareSettings.quick(
        runs=(252, 253), duration=12.0, identify_duration=20.0, inverse_lqr_starts=4
    )
    result = run_comparison(settings, progress=False)
    assert [(r["run"], r["rider"]) for r in result.rows] == [
        (run, k) for k in RIDER_KINDS for run in (252, 253)
    ]
    ident = [r for r in result.rows if r["rider"] == "identified"]
    assert ident[0]["rms_phi"] != ident[1]["rms_phi"]  # different riders (and seeds) per run
    for row in result.rows:
        assert row["speed"] == paper.RUN_SPEEDS[row["run"]] and row["episodes"] == 2
        for key in ("rms_phi", "rms_delta", "rms_y", "rms_torque", "peak_torque", "cost"):
            assert math.isfinite(row[key]) and row[key] >= 0, (row["rider"], key)
        assert row["peak_torque"] >= row["rms_torque"]
        assert 0 <= row["on_belt"] <= row["upright"] <= 100
    # the inverse-LQR rider of run 252 is close to Table 5's (the paper's inverse LQR), not equal
    lqr, inv = result.row(252, "lqr"), result.row(252, "inverse_lqr")
    assert inv["rms_phi"] == pytest.approx(lqr["rms_phi"], rel=0.5)
    assert result.inverse_lqr[252]["J"] <= paper.TABLE4[252].J * 1.01
    # every rider met the same perturbations: the same speeds, seeds and env, so the same pulses,
    # which depend on the seed alone, not on what the rider does
    # (every rider's episodes are seeded settings.seed + i, run-major, as evaluate_rider seeds them)
    batch = [paper.RUN_SPEEDS[r] for r in settings.runs for _ in range(settings.episodes)]
    seed = settings.seed
    (w_lqr, live_lqr), (w_ppo, live_ppo) = (_pulse_forces(k, settings, batch, seed) for k in ("lqr", "ppo"))
    both = live_lqr & live_ppo
    assert both.mean() > 0.9  # both riders ride (almost) every episode to its end
    assert (np.abs(np.where(both, w_lqr, 0.0)).max(axis=0) > 10.0).all()  # a pulse in every episode
    assert_allclose(w_ppo[both], w_lqr[both], rtol=0, atol=0)  # two different riders, the same pulses
    # identification of the learned rider
    (entry,) = result.identification
    assert entry["run"] == 252 and entry["samples"] == 4000
    assert entry["human"] == paper.table3_gains(252)
    assert 0 < entry["ppo_full_vaf"] <= 100 and set(entry["ppo_reduced"]) <= set(entry["ppo_full"])
    # the learned rider steers into the fall: a positive roll gain, like every human rider
    assert entry["ppo_linearised"]["phi"] > 0
    table = format_table(result)
    assert "| 252 | 4.25 | PPO (" not in table and "| 252 | 4.25 | PPO |" in table
    assert "human" in table and "kphi_p" in table
    files = write_outputs(result, tmp_path / "cmp")
    assert {p.name for p in files.values()} >= {"compare.md", "compare.csv", "compare.json"}
    data = json.loads((tmp_path / "cmp" / "compare.json").read_text())
    assert len(data["rows"]) == 2 * len(RIDER_KINDS) and data["identification"][0]["run"] == 252
    assert not list((tmp_path / "cmp").glob(".*.tmp"))


def test_compare_command_line(tmp_path, capsys):
    from riders.cli import compare as module

    out = tmp_path / "c"
    argv = [
        "--quick",
        "--runs",
        "191",
        "--riders",
        "lqr",
        "ppo",
        "--duration",
        "3",
        "--no-identify",
        "--no-progress",
        "--out",
        str(out),
    ]
    assert module.main(argv) == 0
    text = capsys.readouterr().out
    assert "LQR (Table 5)" in text and "| 191 | 6.06 | PPO |" in text
    assert (out / "compare.csv").read_text().count("\n") == 3  # header + two riders
    assert module.main(["--quick", "--runs", "12", "--no-progress", "--out", str(out)]) == 2
    assert "run" in capsys.readouterr().err
