"""Environment throughput against CartPole-v1 in the same run: the environments section of ``run_all.py``.

    python benchmarks/env_throughput.py [--steps 20000] [--num-envs 4096] [--vec-steps 200] [--repeats 7]
                                        [--ids ...] [--breakdown-ids ...]

Every rate is per CPU-second of this process (all its threads; ``time.process_time``), so that a
load elsewhere on a shared machine changes it less than it changes wall time. Single env: steps
per CPU-second through ``gym.make`` (all default wrappers), zero actions, reset on truncation.
Vector env: env-steps per CPU-second of the native vector env (``gym.make_vec``, the id's
``vector_entry_point``) at ``--num-envs`` sub-environments. Each value is the best of
``--repeats`` timings, and so is its anchor, CartPole-v1 timed just before each of the id's timings
so that a load on the machine hits both alike. Each row of the table: the value, its anchor
(CartPole-v1's one env, or its native vector env at the same size), the anchor's value, the ratio
and the target with whether it is met: one env >= 1.0x CartPole-v1's one env; vector env against
CartPole-v1's native vector env >= 0.9x on the paper sea, >= 0.8x on random seas, >= 0.6x on
irregular seas. Then the vector env's step on ``--breakdown-ids`` part by part (random numbers,
propagation, episode start, the rest; ns per env-step against the whole step, over a cycle of
whole episodes): where the time of a missed target goes.
"""

from __future__ import annotations

import argparse
import math
import time

import gymnasium as gym
import numpy as np

import ship_gym
from harness import ANCHOR_ID, VECTOR_ENVS, BenchRow, format_table, timed_steps, vector_target
from ship_gym.threads import as_ship_gym_process


def single_env_rate(env_id: str, steps: int) -> float:
    """Steps per CPU-second of one env through ``gym.make`` (default wrappers), zero actions, reset at the end."""
    env = gym.make(env_id)
    env.reset(seed=0)
    action = env.action_space.sample() * 0
    if isinstance(env.action_space, gym.spaces.Discrete):
        action = 0
    start = time.process_time()
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()
    return steps / (time.process_time() - start)


def vector_env_rate(env_id: str, num_envs: int, steps: int) -> float:
    """Env-steps per CPU-second of the id's native vector env (``vector_entry_point``), zero actions."""
    venv = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point")
    venv.reset(seed=0)
    return num_envs * steps / timed_steps(venv, steps)


ENV_TIMINGS = (20_000, 200, 7)
"""``(single-env steps, vector steps, repeats)`` of the environments' rows (:func:`paired_env_rates`)."""


def paired_env_rates(ids, steps: int, num_envs: int, vec_steps: int, repeats: int) -> dict:
    """``{id: (one-env steps/s, vector env-steps/s, CartPole-v1's one-env steps/s, its vector
    env-steps/s)}``, each the best of ``repeats``. The anchor is paired with every measurement: CartPole
    runs just before each of the id's own timings, and each id is divided by the anchor timed beside
    it: a load on a shared machine comes and goes within seconds, and an anchor timed once per round
    of all the ids is seconds away from most of them. Many short timings (:data:`ENV_TIMINGS`)
    catch both at the machine's full speed more often than a few long ones."""
    best = {}
    for _ in range(repeats):
        for env_id in ids:
            anchor_one, one = single_env_rate(ANCHOR_ID, steps), single_env_rate(env_id, steps)
            anchor_vec, vec = vector_env_rate(ANCHOR_ID, num_envs, vec_steps), vector_env_rate(env_id, num_envs, vec_steps)
            best[env_id] = tuple(map(max, best.get(env_id, (0.0,) * 4), (one, vec, anchor_one, anchor_vec)))
    return best


def env_rows(best: dict, num_envs: int = VECTOR_ENVS) -> list[BenchRow]:
    """Two rows per id of :func:`paired_env_rates`' result: its one env and its native vector env, each
    against its paired anchor (the vector target holds at :data:`VECTOR_ENVS` sub-environments only)."""
    rows = []
    for env_id, (s, v, one, vec) in best.items():
        rows.append(BenchRow("environments", f"{env_id}, one env via gym.make", "steps per CPU-s", s,
                             f"{ANCHOR_ID}, one env via gym.make, timed beside it", one, (">=", 1.0)))
        rows.append(BenchRow("environments", f"{env_id}, native vector env @{num_envs}", "env-steps per CPU-s", v,
                             f"{ANCHOR_ID}, native vector env @{num_envs}, timed beside it", vec,
                             vector_target(env_id) if num_envs == VECTOR_ENVS else None))
    return rows


ENV_BREAKDOWN_IDS = ("ShipEstimate-v0", "ShipEstimateRandomSea-v0")
"""The ids whose native vector env step is broken down by part (:func:`vector_env_breakdown`):
the paper and the random sea, whose vector targets are the hardest."""


class ExclusiveTimes:
    """Exclusive wall time by part: a part entered inside another pauses the outer one's clock, so
    that the parts add up to the outermost one's time."""

    def __init__(self):
        self.seconds: dict[str, float] = {}
        self._open: list[list] = []  # [part, since] of the parts entered and not left, innermost last

    def _charge(self, entry, now: float) -> None:
        self.seconds[entry[0]] = self.seconds.get(entry[0], 0.0) + now - entry[1]

    def timed(self, part: str, f):
        """``f`` with its time, less that of the parts entered within it, charged to ``part``."""
        def run(*args, **kwargs):
            now = time.perf_counter()
            if self._open:
                self._charge(self._open[-1], now)
            self._open.append([part, now])
            try:
                return f(*args, **kwargs)
            finally:
                now = time.perf_counter()
                self._charge(self._open.pop(), now)
                if self._open:
                    self._open[-1][1] = now
        return run


class TimedGenerator:
    """An env's ``np_random`` whose every call is timed as the part ``"draws"`` and whose normals
    are counted; the numbers themselves are the generator's, so the trajectory is unchanged."""

    NORMALS = ("standard_normal", "normal")

    def __init__(self, rng: np.random.Generator, parts: ExclusiveTimes):
        self._rng, self._parts, self.normals = rng, parts, 0

    def __getattr__(self, name):
        attr = getattr(self._rng, name)
        if not callable(attr):
            return attr

        def draw(*args, **kwargs):
            out = attr(*args, **kwargs)
            if name in self.NORMALS:
                self.normals += np.size(out)
            return out
        return self._parts.timed("draws", draw)


VECTOR_STEP_PARTS = (
    ("draws", "random numbers: np_random's normals and uniforms"),
    ("propagation", "propagation: the waves' phasors and the ship, a block of columns at a time"),
    ("episode start", "episode start: the new seas, x(0) and phasors, less their draws and propagation"),
    ("step", "the rest: actions check, reward, observation and info, chunk buffers"),
)
"""The parts of :func:`vector_env_breakdown`, in the table's order: key and label."""


def vector_env_breakdown(env_id: str, num_envs: int = VECTOR_ENVS, repeats: int = 3) -> list[BenchRow]:
    """The native vector env's step part by part over whole episodes, in ns per env-step, each
    against the whole step of the same episodes (the ratio is the part's share): the random numbers
    (every call of the env's ``np_random``, with the normals drawn per env-step and the cost of
    each), the propagation (the simulator's wave forcing and ship recursion, the process noise's
    products), the episode start (the rest of the reset: seas to wave blocks and phasors) and the
    rest of the env's step. Each part is timed in place, within the same steps (:class:`ExclusiveTimes`:
    exclusive times, which add up to the whole). One timing is a whole cycle of episodes from an
    autoreset on: each episode of T steps starts ``T mod CHUNK`` columns further into the
    simulator's chunk than the one before, and the columns it draws depend on where it starts, so
    the cycle (``CHUNK / gcd(T, CHUNK)`` episodes: 8 of 200 steps) pays the draws on average. The
    best of ``repeats`` cycles is kept. A last row gives the CPU time of the process per env-step
    against the same whole step: the ratio is the cores kept busy."""
    from ship_gym.envs.simulator import CHUNK

    venv = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point")
    env = venv.unwrapped
    T = env.task.episode_steps
    actions = np.zeros(venv.action_space.shape, dtype=venv.action_space.dtype)
    venv.reset(seed=0)
    for _ in range(T):  # to the end of the first episode: the next step autoresets every sub-env
        venv.step(actions)
    parts = ExclusiveTimes()
    rng = TimedGenerator(env.np_random, parts)
    env.np_random = rng
    sim = env._sim
    sim._run = parts.timed("propagation", sim._run)
    sim._process_noise = parts.timed("propagation", sim._process_noise)
    sim.reset = parts.timed("episode start", sim.reset)
    step = parts.timed("step", venv.step)
    steps = T * (CHUNK // math.gcd(T, CHUNK))
    best = None
    for _ in range(max(1, repeats)):
        parts.seconds.clear()
        rng.normals = 0
        cpu = time.process_time()
        for _ in range(steps):
            step(actions)
        cpu = time.process_time() - cpu
        whole = sum(parts.seconds.values())
        if best is None or whole < best[0]:
            best = (whole, dict(parts.seconds), rng.normals, cpu)
    venv.close()
    whole, seconds, normals, cpu = best
    scale = 1e9 / (num_envs * steps)
    per_step = normals / (num_envs * steps)
    rows = []
    for key, label in VECTOR_STEP_PARTS:
        if key == "draws" and normals:
            label += (f" ({per_step:.2f} normals per env-step, {seconds.get(key, 0.0) * scale / per_step:.1f} ns "
                      "per normal, uniforms included)")
        rows.append(BenchRow("environments", f"native vector env step, {env_id}, {num_envs} envs, {label}",
                             "ns/env-step", seconds.get(key, 0.0) * scale,
                             "the whole vector step, same episodes (ratio: the part's share)", whole * scale))
    rows.append(BenchRow("environments", f"native vector env step, {env_id}, {num_envs} envs, CPU time of the process",
                         "ns/env-step", cpu * scale, "the whole vector step, same episodes (ratio: cores busy)", whole * scale))
    return rows


def main(argv=None) -> int:
    as_ship_gym_process()
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    steps, vec_steps, repeats = ENV_TIMINGS
    parser.add_argument("--steps", type=int, default=steps, help="single-env steps per timing")
    parser.add_argument("--num-envs", type=int, default=VECTOR_ENVS)
    parser.add_argument("--vec-steps", type=int, default=vec_steps, help="vector steps per timing")
    parser.add_argument("--repeats", type=int, default=repeats)
    parser.add_argument("--ids", nargs="*", default=list(ship_gym.ENV_IDS))
    parser.add_argument("--breakdown-ids", nargs="*", default=list(ENV_BREAKDOWN_IDS),
                        help="ids whose vector env step is broken down by part (none: --breakdown-ids)")
    args = parser.parse_args(argv)
    best = paired_env_rates(args.ids, args.steps, args.num_envs, args.vec_steps, args.repeats)
    rows = env_rows(best, args.num_envs)
    for env_id in args.breakdown_ids:
        rows += vector_env_breakdown(env_id, args.num_envs)
    print(format_table(rows, "environment throughput; ratio = value / anchor value"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
