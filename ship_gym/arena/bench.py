"""Throughput figures behind ``ship-gym bench`` and ``benchmarks/``, as one table.

Every line of the table is one :class:`Figure`: what is measured (with its unit), its value, the
anchor it is compared with, the anchor's value measured in the same run, the ratio value / anchor
and, where one exists, the target on that ratio with whether it is met. These machines are shared
and noisy, so the figures are printed, never asserted in tests.

* environments: steps/s of one env through ``gym.make`` against CartPole-v1's one env (target
  >= 1.0x), and env-steps/s of the native vector env at 4096 sub-environments against CartPole-v1's
  native vector env at 4096 (targets by sea: >= 1.5x paper, >= 1.0x random, >= 0.5x irregular);
  on the paper and the random sea the vector step part by part (ns per env-step against the whole
  step: the random numbers, the propagation, the episode start, the rest), and the CPU time of the
  process per env-step;
* random numbers: ns per normal of each way to draw the envs' normals against their own draws
  (float64 ziggurat on ``np_random``) timed beside it: the ones that keep the stream and the faster
  generators that would change it;
* filters: filter-steps/s of kalman-matched over 4096 envs against a filterpy ``KalmanFilter`` loop
  on the same model and the same measurements (target >= 1000x), on the paper sea and, clairvoyant,
  on the per-episode models of the random and irregular seas (filterpy runs each episode's dense
  model; the clairvoyant filter is the ship filter with the waves' known forcing, O(N) per step);
  the estimates of both are compared (max abs difference). The Lainiotis bank is compared with
  kalman-matched on the same episodes: the price of adaptivity, no target. On the irregular sea
  the clairvoyant step is broken down by part (ns per filter-step against the whole step: the
  episode start, the wave forcing, the ship step, the gain rows, the output, the rest);
* evaluation: the wall time of ``ship-gym leaderboard`` run as a user runs it (a fresh process,
  start-up and figures included) against its budget (10 s ``--quick``, 60 s full).
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass

import gymnasium as gym
import numpy as np

import ship_gym
from ship_gym.arena.leaderboard import FULL_EPISODES, QUICK_EPISODES

VECTOR_ENVS = 4096

VECTOR_TARGETS = {"paper": 1.5, "random": 1.0, "irregular": 0.5}
"""Targets of the native vector env at :data:`VECTOR_ENVS` against CartPole-v1's, by sea kind:
the more components a sea has, the more work an env-step is."""


def vector_target(env_id: str) -> tuple[str, float] | None:
    """The target of ``env_id``'s native vector env at :data:`VECTOR_ENVS` (None: none)."""
    entry = ship_gym.registration.SHIP_ENV_IDS.get(env_id)
    return None if entry is None else (">=", VECTOR_TARGETS[entry[2]])
"""Sub-environments of the vector-env and filter figures."""

QUICK_BUDGET = 10.0
FULL_BUDGET = 60.0
"""Wall-time budgets (s) of ``ship-gym leaderboard --quick`` and of the full leaderboard."""

FILTER_IDS = ("ShipEstimate-v0", "ShipEstimateRandomSea-v0", "ShipEstimateIrregular-v0")
"""The ids of the kalman-matched figures: paper sea (one shared model), random and irregular
seas (one model per episode, read by the clairvoyant filter)."""

LAINIOTIS_IDS = ("ShipEstimateRandomSea-v0",)

BREAKDOWN_IDS = ("ShipEstimateIrregular-v0",)
"""The ids whose clairvoyant kalman-matched step is broken down by part (:func:`clairvoyant_breakdown`)."""


# ---------------------------------------------------------------------------------------------
# the table
@dataclass(frozen=True)
class Figure:
    """One line of the table. ``target`` is ``(">=" or "<=", bound)`` on the ratio, or None."""

    section: str
    measured: str
    unit: str
    value: float
    anchor: str
    anchor_value: float
    target: tuple[str, float] | None = None

    @property
    def ratio(self) -> float:
        return self.value / self.anchor_value if self.anchor_value > 0 else math.inf

    @property
    def met(self) -> bool | None:
        if self.target is None:
            return None
        op, bound = self.target
        return self.ratio >= bound if op == ">=" else self.ratio <= bound


def format_value(value: float, unit: str) -> str:
    if not math.isfinite(value):
        return str(value)
    if unit == "s" or abs(value) < 100:
        return f"{value:,.1f}"
    return f"{value:,.0f}"


def format_ratio(ratio: float) -> str:
    if not math.isfinite(ratio):
        return str(ratio)
    if ratio >= 100:
        return f"{ratio:,.0f}x"
    if ratio >= 10:
        return f"{ratio:.1f}x"
    return f"{ratio:.2f}x"


def format_target(fig: Figure) -> tuple[str, str]:
    """``(target, result)`` cells: ``(">= 1.5x", "met")`` or ``"not met"``, ``("-", "-")`` without a target."""
    if fig.target is None:
        return "-", "-"
    op, bound = fig.target
    bound_text = f"{bound:.1f}x" if bound < 10 else f"{bound:.0f}x"
    return f"{op} {bound_text}", "met" if fig.met else "not met"


COLUMNS = ("measured [unit]", "value", "anchor (measured in the same run)", "anchor value", "ratio", "target", "result")


def figure_cells(fig: Figure) -> tuple[str, ...]:
    target, result = format_target(fig)
    return (f"{fig.measured} [{fig.unit}]", format_value(fig.value, fig.unit), fig.anchor,
            format_value(fig.anchor_value, fig.unit), format_ratio(fig.ratio), target, result)


def format_table(figures: list[Figure], title: str | None = None) -> str:
    """The figures as one aligned table, a section line wherever the section changes; ratio =
    value / anchor value."""
    rows = [figure_cells(f) for f in figures]
    widths = [max([len(c)] + [len(r[i]) for r in rows]) for i, c in enumerate(COLUMNS)]
    right = {1, 3, 4}  # numbers

    def line(cells) -> str:
        return "  ".join(c.rjust(w) if i in right else c.ljust(w) for i, (c, w) in enumerate(zip(cells, widths))).rstrip()

    out = [title] if title else []
    out += [line(COLUMNS), line("-" * w for w in widths)]
    section = None
    for fig, cells in zip(figures, rows):
        if fig.section != section:
            section = fig.section
            out.append(f"-- {section}")
        out.append(line(cells))
    return "\n".join(out)


def best_seconds(f, repeats: int) -> float:
    """The least wall time of ``repeats`` calls of ``f()`` (at least one)."""
    seconds = []
    for _ in range(max(1, repeats)):
        t0 = time.perf_counter()
        f()
        seconds.append(time.perf_counter() - t0)
    return min(seconds)


# ---------------------------------------------------------------------------------------------
# environments
def single_env_rate(env_id: str, steps: int) -> float:
    """Steps/s of one env through ``gym.make`` (default wrappers), zero actions, reset at the end."""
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


def timed_steps(venv, steps: int, warmup: int = 1) -> float:
    """Seconds of ``steps`` zero-action steps of a reset vector env after ``warmup`` untimed ones."""
    actions = np.zeros(venv.action_space.shape, dtype=venv.action_space.dtype)
    for _ in range(warmup):
        venv.step(actions)
    start = time.perf_counter()
    for _ in range(steps):
        venv.step(actions)
    return time.perf_counter() - start


def vector_env_rate(env_id: str, num_envs: int, steps: int) -> float:
    """Env-steps/s of the id's native vector env (``vector_entry_point``), zero actions."""
    venv = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point")
    venv.reset(seed=0)
    return num_envs * steps / timed_steps(venv, steps)


ANCHOR_ID = "CartPole-v1"

ENV_TIMINGS = (20_000, 200, 7)
"""``(single-env steps, vector steps, repeats)`` of the environments' figures (:func:`measure`)."""


def measure(ids, steps: int, num_envs: int, vec_steps: int, repeats: int) -> dict:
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


def env_figures(best: dict, num_envs: int = VECTOR_ENVS) -> list[Figure]:
    """Two lines per id of :func:`measure`'s result: its one env and its native vector env, each
    against its paired anchor (the vector target holds at :data:`VECTOR_ENVS` sub-environments only)."""
    figures = []
    for env_id, (s, v, one, vec) in best.items():
        figures.append(Figure("environments", f"{env_id}, one env via gym.make", "steps/s", s,
                              f"{ANCHOR_ID}, one env via gym.make, timed beside it", one, (">=", 1.0)))
        figures.append(Figure("environments", f"{env_id}, native vector env @{num_envs}", "env-steps/s", v,
                              f"{ANCHOR_ID}, native vector env @{num_envs}, timed beside it", vec,
                              vector_target(env_id) if num_envs == VECTOR_ENVS else None))
    return figures


ENV_BREAKDOWN_IDS = ("ShipEstimate-v0", "ShipEstimateRandomSea-v0")
"""The ids whose native vector env step is broken down by part (:func:`vector_env_breakdown`):
the paper and the random sea, whose vector targets are the hardest."""


class _Parts:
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


class _TimedGenerator:
    """An env's ``np_random`` whose every call is timed as the part ``"draws"`` and whose normals
    are counted; the numbers themselves are the generator's, so the trajectory is unchanged."""

    NORMALS = ("standard_normal", "normal")

    def __init__(self, rng: np.random.Generator, parts: _Parts):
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


def vector_env_breakdown(env_id: str, num_envs: int = VECTOR_ENVS, repeats: int = 3) -> list[Figure]:
    """The native vector env's step part by part over whole episodes, in ns per env-step, each
    against the whole step of the same episodes (the ratio is the part's share): the random numbers
    (every call of the env's ``np_random``, with the normals drawn per env-step and the cost of
    each), the propagation (the simulator's wave forcing and ship recursion, the process noise's
    products), the episode start (the rest of the reset: seas to wave blocks and phasors) and the
    rest of the env's step. Each part is timed in place, within the same steps (:class:`_Parts`:
    exclusive times, which add up to the whole). One timing is a whole cycle of episodes from an
    autoreset on: each episode of T steps starts ``T mod CHUNK`` columns further into the
    simulator's chunk than the one before, and the columns it draws depend on where it starts, so
    the cycle (``CHUNK / gcd(T, CHUNK)`` episodes: 8 of 200 steps) pays the draws on average. The
    best of ``repeats`` cycles is kept. A last line gives the CPU time of the process per env-step
    against the same whole step: the ratio is the cores kept busy."""
    from ship_gym.envs.simulator import CHUNK

    venv = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point")
    env = venv.unwrapped
    T = env.task.episode_steps
    actions = np.zeros(venv.action_space.shape, dtype=venv.action_space.dtype)
    venv.reset(seed=0)
    for _ in range(T):  # to the end of the first episode: the next step autoresets every sub-env
        venv.step(actions)
    parts = _Parts()
    rng = _TimedGenerator(env.np_random, parts)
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
    figures = []
    for key, label in VECTOR_STEP_PARTS:
        if key == "draws" and normals:
            label += (f" ({per_step:.2f} normals per env-step, {seconds.get(key, 0.0) * scale / per_step:.1f} ns "
                      "per normal, uniforms included)")
        figures.append(Figure("environments", f"native vector env step, {env_id}, {num_envs} envs, {label}",
                              "ns/env-step", seconds.get(key, 0.0) * scale,
                              "the whole vector step, same episodes (ratio: the part's share)", whole * scale))
    figures.append(Figure("environments", f"native vector env step, {env_id}, {num_envs} envs, CPU time of the process",
                          "ns/env-step", cpu * scale, "the whole vector step, same episodes (ratio: cores busy)", whole * scale))
    return figures


RANDOM_NUMBERS = 786_432
"""Normals per timing of :func:`random_number_figures`: one chunk refill of 4096 sub-environments
(3 normals per column, 64 columns)."""


def _box_muller(rng: np.random.Generator, dtype):
    """Normals from pairs of ``rng``'s uniforms (Box-Muller's basic, trigonometric form), ``dtype`` throughout."""
    def draw(out):
        half = out.size // 2
        u, v = rng.random(half, dtype=dtype), rng.random(half, dtype=dtype)
        r = np.sqrt(dtype(-2.0) * np.log1p(-u))
        t = dtype(2 * np.pi) * v
        np.multiply(r, np.cos(t), out=out[:half])
        np.multiply(r, np.sin(t), out=out[half:])
        return out
    return draw


def random_number_options(rng: np.random.Generator) -> list[tuple[str, type, object]]:
    """``(label, dtype, draw(out) -> normals)`` of the ways to draw a chunk's normals from ``rng``
    (an env's ``np_random``), into ``out`` where the way has one: the envs' own (the first), the
    same stream drawn otherwise, and the other generators, which would each change every trajectory."""
    kinds = (np.random.SFC64, np.random.PCG64DXSM, np.random.MT19937, np.random.Philox)
    # seeded from np_random's seed sequence: spawning draws nothing from its stream
    sfc, dxsm, mt, philox = (np.random.Generator(kind(seq)) for kind, seq in
                             zip(kinds, rng.bit_generator.seed_seq.spawn(len(kinds))))

    def calls_of(size):
        def draw(out):
            for i in range(0, out.size, size):
                rng.standard_normal(out=out[i:i + size])
            return out
        return draw

    return [
        ("float64 ziggurat on np_random into a kept buffer (the envs' draws)", np.float64, lambda out: rng.standard_normal(out=out)),
        ("float64 on np_random, into a new array (the same stream)", np.float64, lambda out: rng.standard_normal(out.size)),
        ("float64 on np_random, in calls of 4 096 (the same stream)", np.float64, calls_of(4096)),
        ("float64 on np_random, in calls of 262 144 (the same stream)", np.float64, calls_of(262_144)),
        ("float32 ziggurat on np_random (another stream)", np.float32, lambda out: rng.standard_normal(out=out, dtype=np.float32)),
        ("SFC64 child generator seeded from np_random (another stream)", np.float64, lambda out: sfc.standard_normal(out=out)),
        ("SFC64 child, float32 (another stream)", np.float32, lambda out: sfc.standard_normal(out=out, dtype=np.float32)),
        ("PCG64DXSM child (another stream)", np.float64, lambda out: dxsm.standard_normal(out=out)),
        ("MT19937 child (another stream)", np.float64, lambda out: mt.standard_normal(out=out)),
        ("Philox child (another stream)", np.float64, lambda out: philox.standard_normal(out=out)),
        ("Box-Muller on np_random's uniform doubles (another stream)", np.float64, _box_muller(rng, np.float64)),
        ("Box-Muller in float32 (another stream, 24-bit normals)", np.float32, _box_muller(rng, np.float32)),
        ("a uniform double on np_random, for scale (not a normal)", np.float64, lambda out: rng.random(out=out)),
    ]


def random_number_figures(n: int = RANDOM_NUMBERS, repeats: int = 7, rounds: int = 3) -> list[Figure]:
    """ns per normal of each of :func:`random_number_options`, against the envs' own draws timed
    right after it in every round (the ratio: below 1 is faster); each the best of ``rounds`` x
    ``repeats`` timings of ``n`` normals."""
    options = random_number_options(np.random.default_rng(0))
    buffers = {dtype: np.empty(n, dtype) for dtype in (np.float64, np.float32)}

    def seconds(draw, dtype) -> float:
        return best_seconds(lambda: draw(buffers[dtype]), repeats)

    (_, own_dtype, own), rest = options[0], options[1:]
    best = {}
    for _ in range(max(1, rounds)):
        for label, dtype, draw in rest:
            pair = (seconds(draw, dtype), seconds(own, own_dtype))
            best[label] = tuple(map(min, best.get(label, pair), pair))
    scale = 1e9 / n
    return [Figure("random numbers", label, "ns/normal", value * scale, options[0][0] + ", timed beside it",
                   anchor * scale) for label, (value, anchor) in best.items()]


# ---------------------------------------------------------------------------------------------
# filters
@dataclass
class Episodes:
    """Recorded episodes of an id's native vector env: what a filter sees and the env's models."""

    env_id: str
    task: object
    zs: np.ndarray  # (T, n, 1) float32 measurements, as the env emits them
    model: object  # LinearGaussianModel of every episode (F, m0 batched on random seas)
    seas: np.ndarray  # (n, sea size), ``info["sea"]`` at the reset

    @property
    def n(self) -> int:
        return self.zs.shape[1]

    @property
    def steps(self) -> int:
        return self.zs.shape[0]

    def subset(self, n: int):
        """The first n episodes' models, one per episode: a LinearGaussianModel with F ``(n, d, d)``."""
        from ship_gym.model import LinearGaussianModel

        m = self.model
        F = m.F[:n] if m.batched else np.broadcast_to(m.F, (n,) + m.F.shape)
        m0 = m.m0[:n] if m.m0.ndim == 2 else np.broadcast_to(m.m0, (n,) + m.m0.shape)
        return LinearGaussianModel(F, m.H, m.Q, m.R, m0, m.P0)


def record_episodes(env_id: str, n_envs: int, steps: int | None = None, seed: int | None = None) -> Episodes:
    """The first ``steps`` measurements (default: the whole episode) of ``n_envs`` episodes of the
    id's native vector env reset with ``seed`` (default: the evaluation seed), with copies of the
    env's model of each episode (``venv.lgm``) and their seas."""
    from ship_gym.arena.evaluation import make_vector_env
    from ship_gym.model import LinearGaussianModel
    from ship_gym.task import EVAL_SEED

    venv = make_vector_env(env_id, n_envs)
    try:
        task = venv.task
        T = task.episode_steps if steps is None else min(int(steps), task.episode_steps)
        obs, info = venv.reset(seed=EVAL_SEED if seed is None else seed)
        lgm = venv.unwrapped.lgm
        model = LinearGaussianModel(*(np.array(a, copy=True) for a in (lgm.F, lgm.H, lgm.Q, lgm.R, lgm.m0, lgm.P0)))
        seas = np.array(info["sea"], copy=True)
        zs = np.empty((T,) + obs.shape, dtype=obs.dtype)
        zs[0] = obs
        actions = np.zeros(venv.action_space.shape, dtype=venv.action_space.dtype)
        for t in range(1, T):
            obs, *_ = venv.step(actions)
            zs[t] = obs
    finally:
        venv.close()
    return Episodes(env_id, task, zs, model, seas)


def time_estimator(est, ep: Episodes, repeats: int = 5, keep_means: bool = True) -> tuple[float, np.ndarray | None]:
    """Best-of-``repeats`` seconds of ``predict`` over the episodes ``ep`` (a privileged filter gets
    their seas through ``observe_seas`` first, as in the arena; beliefs not kept, as in a rollout),
    and the first hypothesis' means ``(T, n, d)`` from one more, untimed, pass."""
    everyone = np.arange(ep.n)
    privileged = bool(getattr(est, "privileged", False))

    def run(means=None) -> float:
        t0 = time.perf_counter()
        if privileged:
            est.observe_seas(everyone, ep.seas)
        state = None
        for z in ep.zs:
            _, state = est.predict(z, state)
            if means is not None:
                means.append(est.means(state)[0].copy())
        return time.perf_counter() - t0

    best = min(run() for _ in range(max(1, repeats)))
    if not keep_means:
        return best, None
    means = []
    run(means)
    return best, np.stack(means)


def filterpy_loop(model, zs: np.ndarray) -> tuple[float, np.ndarray]:
    """filterpy ``KalmanFilter`` per environment, step by step (update at k = 0, then predict +
    update), each on its own episode's model (``model.F``, ``model.m0`` batched or shared);
    seconds and means ``(T, n, d)``."""
    from filterpy.kalman import KalmanFilter

    T, n, _ = zs.shape
    filters = []
    for i in range(n):
        kf = KalmanFilter(dim_x=model.dim_x, dim_z=1)
        F = model.F[i] if model.F.ndim == 3 else model.F
        m0 = model.m0[i] if model.m0.ndim == 2 else model.m0
        kf.F, kf.H, kf.Q, kf.R = np.array(F), np.array(model.H), np.array(model.Q), np.array(model.R)
        kf.x, kf.P = np.array(m0, dtype=float)[:, None], np.array(model.P0)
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


@dataclass
class FilterComparison:
    """kalman-matched over all episodes against filterpy on the first ``n_filterpy`` of them."""

    env_id: str
    sea_kind: str
    dim_x: int
    n_envs: int
    n_filterpy: int
    steps: int
    rate: float  # filter-steps/s of the batched filter
    filterpy_rate: float
    max_abs_diff: float  # of the state estimates x(k|k) over n_filterpy envs x steps x dim_x

    def figure(self) -> Figure:
        """The line of the table; the target (>= 1000x) holds over :data:`VECTOR_ENVS` envs only."""
        target = (">=", 1000.0) if self.n_envs == VECTOR_ENVS else None
        what = "clairvoyant: each episode's sea, ship filter + wave phasors" if self.sea_kind != "paper" else \
            "one shared model"
        return Figure(
            "filters", f"kalman-matched, {self.env_id}, {what}, {self.dim_x} states, {self.n_envs} envs x "
            f"{self.steps} steps", "filter-steps/s", self.rate,
            f"filterpy KalmanFilter loop, same model and measurements, {self.n_filterpy} envs; "
            f"max |x - x_filterpy| {self.max_abs_diff:.1e}", self.filterpy_rate, target,
        )


def compare_with_filterpy(ep: Episodes, n_filterpy: int, repeats: int = 5, filterpy_repeats: int = 3,
                          estimator=None) -> tuple[FilterComparison, float]:
    """kalman-matched (the arena's build for ``ep``'s task; clairvoyant on random seas) over the
    recorded episodes against filterpy on the same models and measurements of the first
    ``n_filterpy``; returns the comparison and the batched filter's best seconds."""
    from baselines import make_baseline

    est = make_baseline("kalman-matched", ep.task) if estimator is None else estimator
    n_filterpy = min(n_filterpy, ep.n)
    model, zs = ep.subset(n_filterpy), ep.zs[:, :n_filterpy]
    # interleaved, the filterpy loops spread among the batched filter's runs: a load that comes and
    # goes hits both (the batched runs are short, and all of them back to back could miss it or sit in it)
    repeats, filterpy_repeats = max(1, repeats), max(1, filterpy_repeats)
    seconds, fp_seconds, ref = np.inf, np.inf, None
    for r in range(repeats):
        seconds = min(seconds, time_estimator(est, ep, 1, keep_means=False)[0])
        for _ in range((r + 1) * filterpy_repeats // repeats - r * filterpy_repeats // repeats):
            t, means = filterpy_loop(model, zs)
            fp_seconds, ref = min(fp_seconds, t), means if ref is None else ref
    last, ours = time_estimator(est, ep, 1)
    seconds = min(seconds, last)
    diff = float(np.max(np.abs(ours[:, :n_filterpy] - ref)))
    cmp = FilterComparison(ep.env_id, ep.task.sea_kind, ep.model.dim_x, ep.n, n_filterpy, ep.steps,
                           ep.n * ep.steps / seconds, n_filterpy * ep.steps / fp_seconds, diff)
    return cmp, seconds


def lainiotis_figure(ep: Episodes, matched_rate: float, repeats: int = 5) -> Figure:
    """The Lainiotis bank over the recorded episodes against kalman-matched on the same episodes."""
    from baselines import make_baseline

    est = make_baseline("lainiotis", ep.task)
    seconds, _ = time_estimator(est, ep, repeats, keep_means=False)
    return Figure(
        "filters", f"lainiotis, {ep.env_id}, bank of {est.n_hypotheses} filters, sea not told, {ep.n} envs x "
        f"{ep.steps} steps", "filter-steps/s", ep.n * ep.steps / seconds,
        "kalman-matched (clairvoyant), same episodes: the cost of adaptivity", matched_rate, None,
    )


def clairvoyant_breakdown(ep: Episodes, repeats: int = 3) -> list[Figure]:
    """kalman-matched's clairvoyant step over the episodes ``ep`` part by part, in ns per
    filter-step, each against the whole ``predict`` step on the same episodes (the ratio is the
    part's share). The parts are timed on their own with the estimator's inputs of a real run:
    the episode start (each sea to its wave blocks and phasors, once per episode), the wave forcing
    (the phasors turned a block of ``WAVE_BLOCK`` steps at a time: the blocks of one episode), the
    ship step, the gain rows, the output; the rest (input checks, state bookkeeping) is what the
    whole step costs beyond them. Empty for a filter that is not clairvoyant (the paper sea)."""
    from baselines import make_baseline
    from baselines.estimators import WAVE_BLOCK

    est = make_baseline("kalman-matched", ep.task)
    if not getattr(est, "clairvoyant", False) or ep.task.sea_kind == "recorded":
        return []
    n, T, N = ep.n, ep.steps, est.n_components
    total, _ = time_estimator(est, ep, repeats, keep_means=False)
    est.observe_seas(np.arange(n), ep.seas)
    _, state = est.predict(ep.zs[0], None)
    waves, zs = state[3], ep.zs[:, :, 0].astype(np.float64)
    blocks = -(-T // WAVE_BLOCK)
    rows = [est._gain_rows(np.full(n, t), t, t) for t in range(T)]
    g, x = est._forcing_of(waves), state[0][:2]
    ahead = waves.ahead[0].real if est.horizon_steps else None

    def forcing():
        for _ in range(blocks):
            est._run_waves(waves.phasors, waves.rotation, WAVE_BLOCK)
            if est.horizon_steps:
                est._run_waves(waves.ahead_phasors, waves.rotation[:N], WAVE_BLOCK)

    def ship():
        xg = state[0]
        for z, r in zip(zs, rows):
            xg = est._ship_step(xg, z, g, None, r)

    def gains():
        k = np.zeros(n, dtype=np.int64)
        for t in range(T):
            est._ship_gains(est._gain_rows(k, t, t))

    def output():
        for _ in range(T):
            est._ship_actions(x, ahead, False)

    phasors = 2 * N + (N if est.horizon_steps else 0)
    parts = [(what, best_seconds(f, repeats)) for what, f in (
        ("episode start: each sea to its wave blocks and phasors", lambda: est._episode_waves(ep.seas)),
        (f"wave forcing: {blocks} blocks of {WAVE_BLOCK} steps, {phasors} phasors", forcing),
        ("ship step: one matmul per step in lockstep", ship),
        ("gain rows: one shared row in lockstep, no gather", gains),
        ("output: float32 actions", output))]
    parts.append(("the rest: input checks, state bookkeeping", max(total - sum(s for _, s in parts), 0.0)))
    scale = 1e9 / (n * T)
    return [Figure("filters", f"clairvoyant kalman-matched step, {ep.env_id}, {n} envs, {what}", "ns/filter-step",
                   seconds * scale, "the whole predict step, same episodes (ratio: the part's share)", total * scale)
            for what, seconds in parts]


def filter_figures(quick: bool = False, n_envs: int = VECTOR_ENVS, steps: int | None = None,
                   n_filterpy: int | None = None, ids=FILTER_IDS, lainiotis_ids=LAINIOTIS_IDS,
                   repeats: int | None = None, breakdown_ids=BREAKDOWN_IDS) -> list[Figure]:
    """kalman-matched on ``ids`` against filterpy (``n_filterpy`` envs: 32 quick, 128 otherwise),
    then the Lainiotis bank on ``lainiotis_ids`` against kalman-matched, then the clairvoyant step
    by part on those of ``breakdown_ids`` among ``ids`` (:func:`clairvoyant_breakdown`)."""
    n_filterpy = n_filterpy if n_filterpy is not None else 32 if quick else 128
    repeats = repeats if repeats is not None else 3 if quick else 5
    figures, lainiotis, breakdown = [], [], []
    for env_id in ids:
        ep = record_episodes(env_id, n_envs, steps)
        cmp, _ = compare_with_filterpy(ep, n_filterpy, repeats)
        figures.append(cmp.figure())
        if env_id in lainiotis_ids:
            lainiotis.append(lainiotis_figure(ep, cmp.rate, repeats))
        if env_id in breakdown_ids:
            breakdown += clairvoyant_breakdown(ep, repeats)
    for env_id in lainiotis_ids:
        if env_id not in ids:
            ep = record_episodes(env_id, n_envs, steps)
            from baselines import make_baseline

            seconds, _ = time_estimator(make_baseline("kalman-matched", ep.task), ep, repeats, keep_means=False)
            lainiotis.append(lainiotis_figure(ep, ep.n * ep.steps / seconds, repeats))
    return figures + lainiotis + breakdown


# ---------------------------------------------------------------------------------------------
# evaluation
def leaderboard_command(out_dir: str, quick: bool) -> list[str]:
    """``ship-gym leaderboard`` as a user runs it, in a fresh interpreter."""
    return [sys.executable, "-m", "ship_gym.cli", "leaderboard", *(["--quick"] if quick else []), "--no-progress",
            "--out", out_dir]


def time_command(argv: list[str]) -> tuple[float, subprocess.CompletedProcess]:
    """Wall time of a whole process (start-up included) and its completed process."""
    start = time.perf_counter()
    proc = subprocess.run(argv, check=False, capture_output=True, text=True)
    return time.perf_counter() - start, proc


def command_figure(label: str, seconds: float, budget: float, returncode: int = 0,
                   detail: str = "") -> Figure:
    """A whole-process wall time against its budget (target: within it)."""
    measured = f"{label}, whole process" + (f" ({detail})" if detail else "")
    if returncode:
        measured += f", FAILED with exit status {returncode}"
    return Figure("evaluation", measured, "s", seconds, f"budget of {label}", budget, ("<=", 1.0))


def leaderboard_detail(out_dir: str, episodes: int) -> str:
    """``"65 runs x 20 episodes, 0 errors"`` from the leaderboard.json the run wrote."""
    try:
        with open(os.path.join(out_dir, "leaderboard.json")) as f:
            rows = json.load(f)["rows"]
    except (OSError, ValueError, KeyError):
        return f"{episodes} episodes per run, no leaderboard.json written"
    errors = sum(bool(r.get("error")) for r in rows)
    return f"{len(rows)} runs x {episodes} episodes, {errors} error{'' if errors == 1 else 's'}"


def leaderboard_figures(quick: bool = False) -> list[Figure]:
    """``ship-gym leaderboard --quick`` against 10 s and, unless ``quick``, the full one against 60 s."""
    runs = [("ship-gym leaderboard --quick", True, QUICK_EPISODES, QUICK_BUDGET)]
    if not quick:
        runs.append(("ship-gym leaderboard", False, FULL_EPISODES, FULL_BUDGET))
    figures = []
    for label, q, episodes, budget in runs:
        with tempfile.TemporaryDirectory(prefix="ship-gym-bench-") as out_dir:
            seconds, proc = time_command(leaderboard_command(out_dir, q))
            detail = leaderboard_detail(out_dir, episodes)
        if proc.returncode:
            tail = (proc.stderr or proc.stdout).strip().splitlines()[-1:] or [""]
            detail += f"; {tail[0][:120]}"
        figures.append(command_figure(label, seconds, budget, proc.returncode, detail))
    return figures


# ---------------------------------------------------------------------------------------------
def title(quick: bool) -> str:
    return (f"ship-gym bench{' --quick' if quick else ''}: each figure against an anchor measured in the same run "
            "on this machine; ratio = value / anchor value")


def run_all(quick: bool = False) -> str:
    """Every figure of the suite in one run, as one table."""
    steps, vec_steps, repeats = (20_000, 100, 1) if quick else ENV_TIMINGS
    ids = ["ShipEstimate-v0", "ShipPredict-v0"] if quick else list(ship_gym.ENV_IDS)
    figures = env_figures(measure(ids, steps, VECTOR_ENVS, vec_steps, repeats), VECTOR_ENVS)
    for env_id in ENV_BREAKDOWN_IDS[:1] if quick else ENV_BREAKDOWN_IDS:
        figures += vector_env_breakdown(env_id, VECTOR_ENVS, 1 if quick else 3)
    figures += random_number_figures(repeats=3 if quick else 7, rounds=1 if quick else 3)
    figures += filter_figures(quick=quick)
    figures += leaderboard_figures(quick=quick)
    return format_table(figures, title(quick))
