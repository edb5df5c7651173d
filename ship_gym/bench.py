"""Throughput measurements behind ``ship-gym bench`` and ``benchmarks/``, each as a ratio against an
anchor measured in the same run (these machines are shared and noisy: never a timed test).

* envs: steps/s of one env through ``gym.make`` and env-steps/s of the native vector env at 4096
  sub-environments, against CartPole-v1 (single, and its native vector env at 4096);
* filters: filter-steps/s of kalman-matched over 4096 envs against a filterpy ``KalmanFilter`` loop
  on the same model (``baselines.benchmark``);
* evaluation: the leaderboard's wall time against its budget (60 s full, 10 s ``--quick``).
"""

from __future__ import annotations

import time

import gymnasium as gym
import numpy as np

import ship_gym


def single_env_rate(env_id: str, steps: int) -> float:
    env = gym.make(env_id)
    env.reset(seed=0)
    action = env.action_space.sample() * 0
    if isinstance(env.action_space, gym.spaces.Discrete):
        action = 0
    start = time.perf_counter()
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()
    return steps / (time.perf_counter() - start)


def vector_env_rate(env_id: str, num_envs: int, steps: int) -> float:
    venv = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point")
    venv.reset(seed=0)
    actions = np.zeros(venv.action_space.shape, dtype=venv.action_space.dtype)
    venv.step(actions)
    start = time.perf_counter()
    for _ in range(steps):
        venv.step(actions)
    return num_envs * steps / (time.perf_counter() - start)


def measure(ids, steps: int, num_envs: int, vec_steps: int, repeats: int) -> dict:
    """``{id: (single steps/s, vector env-steps/s)}`` for CartPole-v1 and the given ids, best of repeats."""
    best = {}
    for _ in range(repeats):
        for env_id in ["CartPole-v1", *ids]:
            s = single_env_rate(env_id, steps)
            v = vector_env_rate(env_id, num_envs, vec_steps)
            old = best.get(env_id, (0.0, 0.0))
            best[env_id] = (max(old[0], s), max(old[1], v))
    return best


def report(best: dict, num_envs: int) -> str:
    anchor_s, anchor_v = best["CartPole-v1"]
    lines = [
        f"{'id':28s} {'single steps/s':>15s} {'x CartPole':>10s} {f'vec@{num_envs} env-steps/s':>24s} {'x CartPole':>10s}",
    ]
    for env_id, (s, v) in best.items():
        lines.append(f"{env_id:28s} {s:15,.0f} {s / anchor_s:10.2f} {v:24,.0f} {v / anchor_v:10.2f}")
    return "\n".join(lines)



def run_all(quick: bool = False) -> str:
    """Every throughput figure of the suite in one run, as text."""
    out = []
    steps, vec_steps, repeats = (20_000, 100, 1) if quick else (100_000, 500, 3)
    ids = ["ShipEstimate-v0", "ShipPredict-v0"] if quick else list(ship_gym.ENV_IDS)
    out.append("== environments (issue 2: single >= 1.0x, vector@4096 >= 1.5x CartPole) ==")
    out.append(report(measure(ids, steps, 4096, vec_steps, repeats), 4096))
    out.append("")
    out.append("== filters (issue 3: kalman-matched over 4096 envs >= 1000x a filterpy loop) ==")
    try:
        from baselines.benchmark import filter_throughput_report
    except ImportError as exc:
        out.append(f"unavailable: {exc}")
    else:
        out.append(filter_throughput_report(quick=quick))
    out.append("")
    out.append("== evaluation (issue 5: full leaderboard <= 60 s, --quick <= 10 s) ==")
    from ship_gym.leaderboard import QUICK_EPISODES, run_leaderboard

    for label, episodes, budget in ([("quick", QUICK_EPISODES, 10.0)] + ([] if quick else [("full", 100, 60.0)])):
        start = time.perf_counter()
        rows = run_leaderboard(episodes=episodes, progress=False)
        elapsed = time.perf_counter() - start
        errors = sum(bool(r.get("error")) for r in rows)
        out.append(f"leaderboard {label:5s}: {len(rows)} runs, {episodes} episodes each, {elapsed:6.1f} s "
                   f"(budget {budget:.0f} s, ratio {elapsed / budget:.2f}), {errors} error rows")
    return "\n".join(out)
