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
from ship_gym.arena.evaluation import evaluate
from ship_gym.arena.leaderboard import FULL_EPISODES, QUICK_EPISODES, run_leaderboard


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


def time_estimator(est, zs: np.ndarray, repeats: int = 5) -> tuple[float, np.ndarray]:
    """Best-of-``repeats`` seconds for one episode ``zs (T, n, 1)`` (beliefs not kept, as in a rollout),
    and the full means ``(T, n, d)`` from one more, untimed, pass."""
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        state = None
        for z in zs:
            _, state = est.predict(z, state)
        best = min(best, time.perf_counter() - t0)
    means, state = [], None
    for z in zs:
        _, state = est.predict(z, state)
        means.append(est.means(state)[0].copy())
    return best, np.stack(means)


def filterpy_loop(model, zs: np.ndarray) -> tuple[float, np.ndarray]:
    """filterpy KalmanFilter per environment, step by step; seconds and means (T, n, d)."""
    from filterpy.kalman import KalmanFilter

    T, n, _ = zs.shape
    filters = []
    for _ in range(n):
        kf = KalmanFilter(dim_x=model.dim_x, dim_z=1)
        kf.F, kf.H, kf.Q, kf.R = model.F.copy(), model.H.copy(), model.Q.copy(), model.R.copy()
        kf.x, kf.P = model.m0[:, None].copy(), model.P0.copy()
        filters.append(kf)
    out = np.empty((T, n, model.dim_x))
    zd = zs.astype(np.float64)
    t0 = time.perf_counter()
    for k in range(T):
        for i, kf in enumerate(filters):
            if k:
                kf.predict()
            kf.update(zd[k, i])
            out[k, i] = kf.x[:, 0]
    return time.perf_counter() - t0, out


def filterpy_best(model, zs, repeats: int = 3) -> tuple[float, np.ndarray]:
    """Best of ``repeats`` filterpy loops (fresh filters each time)."""
    runs = [filterpy_loop(model, zs) for _ in range(repeats)]
    return min(t for t, _ in runs), runs[0][1]


def filter_throughput_report(quick: bool = False, n_envs: int = 4096, T: int = 200) -> str:
    """kalman-matched over ``n_envs`` paper-sea envs against a filterpy loop, as text."""
    from baselines import KalmanEstimator
    from ship_gym.model import LinearGaussianModel, ShipModel, simulate

    n_filterpy = 32 if quick else 128
    lines = []
    model = ShipModel().discretize()
    rng = np.random.default_rng(0)
    _, z = simulate(model, n_envs, T - 1, rng)
    zs = np.ascontiguousarray(z.transpose(1, 0, 2)).astype(np.float32)  # (T, n, 1), as the env emits
    est = KalmanEstimator("kalman-matched", LinearGaussianModel.stack([model]))
    t_ours, ours = time_estimator(est, zs)
    t_fp, ref = filterpy_best(model, zs[:, :n_filterpy])
    ours_rate = n_envs * T / t_ours
    fp_rate = n_filterpy * T / t_fp
    diff = np.max(np.abs(ours[:, :n_filterpy] - ref))
    lines.append(f"kalman-matched, paper sea (8 states), {n_envs} envs x {T} steps")
    lines.append(f"  batched core : {ours_rate:14,.0f} filter-steps/s  ({t_ours * 1e6 / T:.1f} us per batch step)")
    lines.append(f"  filterpy loop: {fp_rate:14,.0f} filter-steps/s  (best of 3 on {n_filterpy} envs x {T} steps)")
    lines.append(f"  ratio        : {ours_rate / fp_rate:14,.0f} x   (target >= 1000 x)")
    lines.append(f"  max |x_ours - x_filterpy| over {n_filterpy} envs x {T} steps x 8 states: {diff:.2e}")
    for env_id, name in (("ShipEstimateRandomSea-v0", "kalman-matched"), ("ShipEstimateIrregular-v0", "kalman-matched"),
                         ("ShipEstimateRandomSea-v0", "lainiotis")):
        res = evaluate(name, env_id, episodes=n_envs, oracle=False)
        lines.append(f"  {name} on {env_id} ({n_envs} envs): {res.steps_per_second:14,.0f} filter-steps/s inside predict")
    return "\n".join(lines)


def run_all(quick: bool = False) -> str:
    """Every throughput figure of the suite in one run, as text."""
    out = []
    steps, vec_steps, repeats = (20_000, 100, 1) if quick else (100_000, 500, 3)
    ids = ["ShipEstimate-v0", "ShipPredict-v0"] if quick else list(ship_gym.ENV_IDS)
    out.append("== environments (targets: single >= 1.0x, vector@4096 >= 1.5x CartPole) ==")
    out.append(report(measure(ids, steps, 4096, vec_steps, repeats), 4096))
    out.append("")
    out.append("== filters (target: kalman-matched over 4096 envs >= 1000x a filterpy loop) ==")
    out.append(filter_throughput_report(quick=quick))
    out.append("")
    out.append("== evaluation (targets: full leaderboard <= 60 s, --quick <= 10 s) ==")
    for label, episodes, budget in ([("quick", QUICK_EPISODES, 10.0)] + ([] if quick else [("full", FULL_EPISODES, 60.0)])):
        start = time.perf_counter()
        rows = run_leaderboard(episodes=episodes, progress=False)
        elapsed = time.perf_counter() - start
        errors = sum(bool(r.get("error")) for r in rows)
        out.append(f"leaderboard {label:5s}: {len(rows)} runs, {episodes} episodes each, {elapsed:6.1f} s "
                   f"(budget {budget:.0f} s, ratio {elapsed / budget:.2f}), {errors} error rows")
    return "\n".join(out)
