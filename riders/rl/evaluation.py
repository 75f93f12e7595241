"""Batched evaluation of any rider on seeded treadmill episodes: survival and ride statistics.

:func:`evaluate_rider` rides ``episodes`` episodes at each of ``speeds`` in one
:class:`bikegym.envs.TreadmillVectorEnv` (one sub-env per episode; sub-env ``i`` is seeded
``seed + i``, so episode ``i`` has the same perturbation schedule for every rider) and steps all
of them at once with the rider's batched ``predict``. An episode *survives* if it reaches
``duration`` without a fall or a wheel leaving the belt.

Statistics are of the true state (the env's info, not the possibly noisy observation), over each
episode's control steps until it ended (both counted in :class:`EvalResult`):

* RMS roll ``phi`` [rad], RMS steer ``delta`` [rad], RMS lateral offset ``y_P`` [m] (rear contact
  from the belt centre), RMS and peak steer torque ``T_delta`` [N m] (the applied torque);
* with ``Q, R`` given, the mean quadratic cost ``x' Q x + u R u`` per second on the LQR state
  ``x = [phi_dot, delta_dot, phi, delta, int delta]`` (``int delta`` integrated by the trapezoidal
  rule from the control-period samples, as :class:`riders.rl.wrappers.LQRCostReward`).

The evaluation of the issue (100 held-out episodes at 2.2, 3.2, 4.3, 6.1 and 7.3 m/s) is
``python -m riders.rl.evaluation --rider pretrained``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .config import EVAL_SPEEDS

__all__ = ["HELDOUT_SEED", "EvalResult", "evaluate_rider", "main"]

#: First seed of the held-out evaluation episodes (training uses seeds < 10^6, its periodic
#: evaluation 10^6 + i).
HELDOUT_SEED = 2_000_000


@dataclass
class EvalResult:
    """Per-episode outcome of :func:`evaluate_rider` (arrays of shape (E,), one per episode).

    Attributes
    ----------
    speed : ndarray
        episode speed [m/s]
    seed : ndarray
        the episode's seed
    survived, fallen, off_belt : ndarray of bool
    time : ndarray
        time ridden [s] (``duration`` if survived)
    steps : ndarray of int
        control steps ridden
    rms_phi, rms_delta, rms_y, rms_torque, peak_torque : ndarray
        [rad, rad, m, N m, N m]
    cost : ndarray
        mean ``x'Qx + uRu`` per second (NaN without ``Q``)
    duration, dt : float
        [s]
    """

    speed: NDArray
    seed: NDArray
    survived: NDArray
    fallen: NDArray
    off_belt: NDArray
    time: NDArray
    steps: NDArray
    rms_phi: NDArray
    rms_delta: NDArray
    rms_y: NDArray
    rms_torque: NDArray
    peak_torque: NDArray
    cost: NDArray
    duration: float
    dt: float
    meta: dict[str, Any] = field(default_factory=dict)

    def speeds(self) -> list[float]:
        """The distinct speeds [m/s], in order of first appearance."""
        return list(dict.fromkeys(self.speed.tolist()))

    def survival(self, speed: float | None = None) -> float:
        """Fraction of episodes that survived (at ``speed``, or over all)."""
        m = self._mask(speed)
        return float(self.survived[m].mean())

    def _mask(self, speed: float | None) -> NDArray[np.bool_]:
        if speed is None:
            return np.ones(len(self.speed), dtype=bool)
        m = np.isclose(self.speed, speed)
        if not m.any():
            raise ValueError(f"no episodes at speed {speed!r} m/s; speeds are {self.speeds()}")
        return m

    def summarize(self, mask: NDArray[np.bool_]) -> dict[str, float]:
        """Survival, falls, off-belt and the step-weighted RMS values of the episodes in ``mask``."""
        m = np.asarray(mask, dtype=bool)
        if m.shape != self.speed.shape or not m.any():
            raise ValueError(f"mask must select some of the {len(self.speed)} episodes")
        w = self.steps[m].astype(float)

        def pooled(rms: NDArray) -> float:
            return float(np.sqrt(np.sum(w * rms[m] ** 2) / np.sum(w)))

        finite_cost = np.all(np.isfinite(self.cost[m]))
        return {
            "speed": float(self.speed[m][0]) if np.all(self.speed[m] == self.speed[m][0]) else math.nan,
            "episodes": int(m.sum()),
            "survival": float(self.survived[m].mean()),
            "falls": int(self.fallen[m].sum()),
            "off_belt": int((self.off_belt[m] & ~self.fallen[m]).sum()),
            "mean_time": float(self.time[m].mean()),
            "rms_phi": pooled(self.rms_phi),
            "rms_delta": pooled(self.rms_delta),
            "rms_y": pooled(self.rms_y),
            "rms_torque": pooled(self.rms_torque),
            "peak_torque": float(self.peak_torque[m].max()),
            "cost": float(np.sum(w * self.cost[m]) / np.sum(w)) if finite_cost else math.nan,
        }

    def summary(self) -> list[dict[str, float]]:
        """One row per speed (:meth:`summarize` of its episodes)."""
        return [self.summarize(self._mask(v)) for v in self.speeds()]


def _rider_dt(rider: Any, dt: float | None) -> tuple[Any, float]:
    rdt = getattr(rider, "dt", None)
    if dt is None:
        if rdt is None:
            raise ValueError("the rider has no control period (rider.dt is None): pass dt")
        return rider, float(rdt)
    dt = float(dt)
    if rdt is not None and not math.isclose(rdt, dt, rel_tol=1e-9):
        if hasattr(rider, "with_dt"):
            return rider.with_dt(dt), dt
        raise ValueError(f"the rider was built for dt = {rdt!r} s but the evaluation asks for dt = {dt!r} s")
    return rider, dt


def evaluate_rider(
    rider: Any,
    speeds: Sequence[float] = EVAL_SPEEDS,
    episodes: int = 100,
    duration: float = 60.0,
    seed: int = HELDOUT_SEED,
    dt: float | None = None,
    env_kwargs: Mapping[str, Any] | None = None,
    Q: ArrayLike | None = None,
    R: float = 1.0,
    speed_seeds: bool = False,
    progress: bool = False,
) -> EvalResult:
    """Ride ``episodes`` seeded episodes at each speed with ``rider`` (batched; module docstring).

    Parameters
    ----------
    rider : Rider
        anything with the SB3 ``predict`` interface over (n, 8) batches; its ``dt`` attribute,
        if set, must equal ``dt`` (a rider with ``with_dt``, like :class:`riders.PPORider`, is
        adapted to it)
    speeds : sequence of float
        forward speeds [m/s]
    episodes : int
        episodes per speed
    duration : float
        episode length [s]
    seed : int
        episode ``j`` at speed index ``s`` has seed ``seed + s * episodes + j`` (``seed + j`` with
        ``speed_seeds=True``)
    dt : float, optional
        control period [s] (default ``rider.dt``)
    env_kwargs : mapping, optional
        further :class:`~bikegym.envs.TreadmillEnv` arguments (e.g. ``obs_noise``, ``pulses``)
    Q : array_like, shape (5,), (5, 5) or (S, 5, 5), optional
        LQR state weights for the cost statistic (one matrix, or one per speed);
        ``R`` [1/(N m)^2] the torque weight
    speed_seeds : bool
        if true, every speed uses the same seeds ``seed + j`` (the same perturbation schedules at
        each speed); by default the seeds are all different
    progress : bool
        show a tqdm bar over the control steps

    Returns
    -------
    EvalResult
    """
    from bikegym.envs.vector import TreadmillVectorEnv

    if isinstance(episodes, bool) or int(episodes) != episodes or episodes < 1:
        raise ValueError(f"episodes must be a positive integer, got {episodes!r}")
    speeds = [float(v) for v in speeds]
    if not speeds or not all(math.isfinite(v) and v > 0 for v in speeds):
        raise ValueError(f"speeds must be positive forward speeds [m/s], got {speeds!r}")
    rider, dt = _rider_dt(rider, dt)
    steps = int(round(duration / dt))
    if steps < 1:
        raise ValueError(f"duration {duration!r} s is shorter than one control period {dt!r} s")
    kwargs = dict(env_kwargs or {})
    for key in ("speed", "dt", "num_envs"):
        if key in kwargs:
            raise ValueError(f"env_kwargs must not set {key!r} (it is an argument of evaluate_rider)")
    ep = int(episodes)
    n = len(speeds) * ep
    speed = np.repeat(speeds, ep)
    seeds = np.array(
        [seed + (j if speed_seeds else s * ep + j) for s in range(len(speeds)) for j in range(ep)]
    )
    env = TreadmillVectorEnv(
        n,
        max_episode_steps=steps,
        autoreset_mode="NextStep",
        speed=(min(speeds), max(speeds)),
        dt=dt,
        **kwargs,
    )
    Qm = None
    if Q is not None:
        Qm = np.asarray(Q, dtype=float)
        Qm = np.diag(Qm) if Qm.shape == (5,) else Qm
        if Qm.shape == (5, 5):
            Qm = np.broadcast_to(Qm, (n, 5, 5))
        elif Qm.shape == (len(speeds), 5, 5):
            Qm = np.repeat(Qm, ep, axis=0)
        else:
            raise ValueError(
                f"Q must have shape (5,), (5, 5) or ({len(speeds)}, 5, 5) (one per speed), got {np.shape(Q)}"
            )
    obs, info = env.reset(seed=seeds.tolist(), options={"speed": speed})
    if hasattr(rider, "reset"):
        rider.reset()
    alive = np.ones(n, dtype=bool)
    count = np.zeros(n, dtype=np.int64)
    fallen = np.zeros(n, dtype=bool)
    off = np.zeros(n, dtype=bool)
    s_phi, s_delta, s_y, s_T, s_cost = (np.zeros(n) for _ in range(5))
    peak = np.zeros(n)
    int_delta = np.zeros(n)
    prev_delta = np.asarray(info["delta"], dtype=float).copy()
    start = np.ones(n, dtype=bool)
    bar = None
    if progress:
        from bikegym.progress import progress_bar

        bar = progress_bar(total=steps, desc=f"evaluating {n} episodes", unit="step", leave=False)
    try:
        for _ in range(steps):
            action, _ = rider.predict(obs, episode_start=start, deterministic=True)
            start = np.zeros(n, dtype=bool)
            obs, _, terminated, truncated, info = env.step(np.asarray(action, dtype=np.float32).reshape(n, 1))
            a = alive
            T = np.asarray(info["T_delta"], dtype=float)
            phi, delta = np.asarray(info["phi"], dtype=float), np.asarray(info["delta"], dtype=float)
            y = np.asarray(info["y_P"], dtype=float)
            count += a
            s_phi += np.where(a, phi * phi, 0.0)
            s_delta += np.where(a, delta * delta, 0.0)
            s_y += np.where(a, y * y, 0.0)
            s_T += np.where(a, T * T, 0.0)
            peak = np.where(a, np.maximum(peak, np.abs(T)), peak)
            if Qm is not None:
                int_delta = int_delta + 0.5 * dt * (prev_delta + delta)
                prev_delta = delta
                x = np.stack([info["phi_dot"], info["delta_dot"], phi, delta, int_delta], axis=1)
                c = np.einsum("ni,nij,nj->n", x, Qm, x) + R * T * T
                s_cost += np.where(a, c, 0.0)
            fallen |= a & np.asarray(info["fallen"], dtype=bool)
            off |= a & np.asarray(info["off_belt"], dtype=bool)
            alive = a & ~(terminated | truncated)
            if bar is not None:
                bar.update(1)
            if not alive.any():
                break
    finally:
        if bar is not None:
            bar.close()
        env.close()
    survived = count >= steps
    survived &= ~(fallen | (off & env.config.terminate_off_belt))
    cnt = np.maximum(count, 1)
    return EvalResult(
        speed=speed,
        seed=seeds,
        survived=survived,
        fallen=fallen,
        off_belt=off,
        time=count * dt,
        steps=count,
        rms_phi=np.sqrt(s_phi / cnt),
        rms_delta=np.sqrt(s_delta / cnt),
        rms_y=np.sqrt(s_y / cnt),
        rms_torque=np.sqrt(s_T / cnt),
        peak_torque=peak,
        cost=(s_cost / cnt) if Qm is not None else np.full(n, math.nan),
        duration=float(duration),
        dt=dt,
        meta={
            "rider": getattr(rider, "name", type(rider).__name__),
            "env_kwargs": {k: repr(v) for k, v in kwargs.items()},
        },
    )


def format_summary(result: EvalResult) -> str:
    """A plain-text table of :meth:`EvalResult.summary`."""
    head = f"{'speed':>6} {'episodes':>8} {'survival':>9} {'falls':>6} {'off belt':>8} {'RMS phi':>8} {'RMS delta':>9} {'RMS y_P':>8} {'RMS T':>7} {'peak T':>7}"
    lines = [
        head,
        f"{'[m/s]':>6} {'':>8} {'[%]':>9} {'':>6} {'':>8} {'[deg]':>8} {'[deg]':>9} {'[m]':>8} {'[N m]':>7} {'[N m]':>7}",
    ]
    for r in result.summary():
        lines.append(
            f"{r['speed']:6.2f} {r['episodes']:8d} {100 * r['survival']:9.1f} {r['falls']:6d} {r['off_belt']:8d} "
            f"{math.degrees(r['rms_phi']):8.3f} {math.degrees(r['rms_delta']):9.3f} {r['rms_y']:8.3f} "
            f"{r['rms_torque']:7.2f} {r['peak_torque']:7.2f}"
        )
    lines.append(
        f"all: {100 * result.survival():.1f} % of {len(result.speed)} episodes survived {result.duration:g} s"
    )
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m riders.rl.evaluation``: the held-out survival evaluation of a PPO rider."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument(
        "--rider",
        default="pretrained",
        help="'pretrained', a run folder or a rider .npz file (default: pretrained)",
    )
    parser.add_argument("--episodes", type=int, default=100, help="episodes per speed (default 100)")
    parser.add_argument(
        "--speeds",
        type=float,
        nargs="+",
        default=list(EVAL_SPEEDS),
        help=f"speeds [m/s] (default: {' '.join(f'{v:g}' for v in EVAL_SPEEDS)})",
    )
    parser.add_argument("--duration", type=float, default=60.0, help="episode length [s] (default: 60)")
    parser.add_argument(
        "--seed",
        type=int,
        default=HELDOUT_SEED,
        help=f"first episode seed (default: {HELDOUT_SEED}, held out)",
    )
    parser.add_argument(
        "--dt", type=float, default=None, help="env control period [s] (default: the rider's)"
    )
    parser.add_argument(
        "--json", default=None, help="also write the per-speed summary to this JSON file (default: none)"
    )
    args = parser.parse_args(argv)
    from riders.ppo import PPORider

    rider = (
        PPORider.pretrained(dt=args.dt)
        if args.rider == "pretrained"
        else PPORider.load(args.rider, dt=args.dt)
    )
    result = evaluate_rider(
        rider, args.speeds, args.episodes, args.duration, args.seed, dt=args.dt, progress=True
    )
    print(f"rider: {args.rider} ({rider!r})")
    print(format_summary(result))
    if args.json:
        from bikegym.files import write_text_atomic

        record = {
            "command": "python -m riders.rl.evaluation "
            + " ".join(argv if argv is not None else sys.argv[1:]),
            "rider": args.rider,
            "episodes_per_speed": args.episodes,
            "duration_s": args.duration,
            "first_seed": args.seed,
            "dt": result.dt,
            "survival": result.survival(),
            "summary": result.summary(),
        }
        write_text_atomic(args.json, json.dumps(record, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
