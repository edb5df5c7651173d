"""Filter throughput of the batched Kalman core against filterpy, and every baseline's MSE on every id.

    python benchmarks/filter_throughput.py            # 4096 envs, 1000 evaluation episodes per id
    python benchmarks/filter_throughput.py --quick    # 4096 envs, 100 episodes
    python benchmarks/filter_throughput.py --quick --filters-only --against REV
    python benchmarks/filter_throughput.py --episodes 300 --page PAGE   # and the numbers beside PAGE

Part 1 is the filters section of ``run_all.py``. kalman-matched, as the arena builds it, runs
over 4096 episodes of each id's native vector env (the evaluation seed, one 200-step episode
each): on ShipEstimate-v0 one shared model (the shared-gain path: one matmul for all means per
step), on ShipEstimateRandomSea-v0 and ShipEstimateIrregular-v0 clairvoyant, with each episode's
own sea (8 and 26 states: the ship filter with the waves' known forcing). Its anchor is a filterpy
``KalmanFilter`` loop (predict + update per environment per step) on the same episodes' models
(the vector env's ``lgm``, dense) and the same measurements, on the first 128 environments (32
with ``--quick``); the estimates of both are compared (max abs difference). Target: >= 1000x the
filterpy loop. The 24-hypothesis Lainiotis bank is compared with kalman-matched on the same
episodes (the cost of adaptivity, no target), and the clairvoyant step on the irregular sea is
broken down by part (ns per filter-step).

``--against REV`` also times the clairvoyant kalman-matched of ``baselines/estimators.py`` at the
git revision REV (read with ``git show``, run as a module of its own: e.g. a revision with the dense
per-episode F) on the same episodes, against this checkout's (target on the irregular sea: >= 5x), and
compares their estimates.

Part 2 is the MSE table (position, and velocity on Estimate ids, in dB) from
``ship_gym.arena.evaluation.evaluate`` on each id's native vector env (``--episodes`` per id).

``--page FILE`` also writes both as a page, and their numbers as JSON beside it.
"""

from __future__ import annotations

import argparse
import subprocess
import time
import types
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import ship_gym
from baselines import BASELINE_NAMES, FORECAST_BASELINE_NAMES, make_baseline
from baselines.filters import matched_design
from harness import (VECTOR_ENVS, BenchRow, add_page_option, best_seconds, check_page_option, format_table, markdown_table,
                     page_header, page_meta, rows_data, rows_from_data, write_page)
from ship_gym.arena.evaluation import evaluate
from ship_gym.model import LinearGaussianModel
from ship_gym.threads import as_ship_gym_process

FILTER_IDS = ("ShipEstimate-v0", "ShipEstimateRandomSea-v0", "ShipEstimateIrregular-v0")
"""The ids of the kalman-matched rows: paper sea (one shared model), random and irregular
seas (one model per episode, read by the clairvoyant filter)."""

LAINIOTIS_IDS = ("ShipEstimateRandomSea-v0",)

CLAIRVOYANT_BREAKDOWN_IDS = ("ShipEstimateIrregular-v0",)
"""The ids whose clairvoyant kalman-matched step is broken down by part (:func:`clairvoyant_breakdown`)."""


@dataclass
class RecordedEpisodes:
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
        m = self.model
        F = m.F[:n] if m.batched else np.broadcast_to(m.F, (n,) + m.F.shape)
        m0 = m.m0[:n] if m.m0.ndim == 2 else np.broadcast_to(m.m0, (n,) + m.m0.shape)
        return LinearGaussianModel(F, m.H, m.Q, m.R, m0, m.P0)


def record_episodes(env_id: str, n_envs: int, steps: int | None = None, seed: int | None = None) -> RecordedEpisodes:
    """The first ``steps`` measurements (default: the whole episode) of ``n_envs`` episodes of the
    id's native vector env reset with ``seed`` (default: the evaluation seed), played as the arena
    plays them (:func:`ship_gym.play.play`, zero actions), with copies of the env's model of each
    episode (``venv.lgm``: still theirs after the last step, the autoreset comes with the next) and
    their seas."""
    from ship_gym.arena.evaluation import make_vector_env
    from ship_gym.play import play
    from ship_gym.task import EVAL_SEED

    venv = make_vector_env(env_id, n_envs)
    try:
        task = venv.task
        played = next(play(None, venv, task, n_envs, EVAL_SEED if seed is None else seed))
        lgm = venv.unwrapped.lgm
        model = LinearGaussianModel(*(np.array(a, copy=True) for a in (lgm.F, lgm.H, lgm.Q, lgm.R, lgm.m0, lgm.P0)))
    finally:
        venv.close()
    T = task.episode_steps if steps is None else min(int(steps), task.episode_steps)
    return RecordedEpisodes(env_id, task, played.obs[:T].copy(), model, played.seas)


def time_estimator(est, ep: RecordedEpisodes, repeats: int = 5, keep_means: bool = True) -> tuple[float, np.ndarray | None]:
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

    def row(self) -> BenchRow:
        """The row of the table; the target (>= 1000x) holds over :data:`VECTOR_ENVS` envs only."""
        target = (">=", 1000.0) if self.n_envs == VECTOR_ENVS else None
        what = "clairvoyant: each episode's sea, ship filter + wave phasors" if self.sea_kind != "paper" else \
            "one shared model"
        return BenchRow(
            "filters", f"kalman-matched, {self.env_id}, {what}, {self.dim_x} states, {self.n_envs} envs x "
            f"{self.steps} steps", "filter-steps/s", self.rate,
            f"filterpy KalmanFilter loop, same model and measurements, {self.n_filterpy} envs; "
            f"max |x - x_filterpy| {self.max_abs_diff:.1e}", self.filterpy_rate, target,
        )


def compare_with_filterpy(ep: RecordedEpisodes, n_filterpy: int, repeats: int = 5, filterpy_repeats: int = 3,
                          estimator=None) -> tuple[FilterComparison, float]:
    """kalman-matched (the arena's build for ``ep``'s task; clairvoyant on random seas) over the
    recorded episodes against filterpy on the same models and measurements of the first
    ``n_filterpy``; returns the comparison and the batched filter's best seconds."""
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


def lainiotis_row(ep: RecordedEpisodes, matched_rate: float, repeats: int = 5) -> BenchRow:
    """The Lainiotis bank over the recorded episodes against kalman-matched on the same episodes."""
    est = make_baseline("lainiotis", ep.task)
    seconds, _ = time_estimator(est, ep, repeats, keep_means=False)
    return BenchRow(
        "filters", f"lainiotis, {ep.env_id}, bank of {est.n_hypotheses} filters, sea not told, {ep.n} envs x "
        f"{ep.steps} steps", "filter-steps/s", ep.n * ep.steps / seconds,
        "kalman-matched (clairvoyant), same episodes: the cost of adaptivity", matched_rate, None,
    )


def clairvoyant_breakdown(ep: RecordedEpisodes, repeats: int = 3) -> list[BenchRow]:
    """kalman-matched's clairvoyant step over the episodes ``ep`` part by part, in ns per
    filter-step, each against the whole ``predict`` step on the same episodes (the ratio is the
    part's share). The parts are timed on their own with the estimator's inputs of a real run:
    the episode start (each sea to its wave blocks and phasors, once per episode), the wave forcing
    (the phasors turned a block of ``WAVE_BLOCK`` steps at a time: the blocks of one episode), the
    ship step, the gain rows, the output; the rest (input checks, state bookkeeping) is what the
    whole step costs beyond them. Empty for a filter that is not clairvoyant (the paper sea)."""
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
    gain_rows = [est._gain_rows(np.full(n, t), t, t) for t in range(T)]
    g, x = est._forcing_of(waves), state[0][:2]
    ahead = waves.ahead[0].real if est.horizon_steps else None

    def forcing():
        for _ in range(blocks):
            est._run_waves(waves.phasors, waves.rotation, WAVE_BLOCK)
            if est.horizon_steps:
                est._run_waves(waves.ahead_phasors, waves.rotation[:N], WAVE_BLOCK)

    def ship():
        xg = state[0]
        for z, r in zip(zs, gain_rows):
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
    return [BenchRow("filters", f"clairvoyant kalman-matched step, {ep.env_id}, {n} envs, {what}", "ns/filter-step",
                     seconds * scale, "the whole predict step, same episodes (ratio: the part's share)", total * scale)
            for what, seconds in parts]


def filter_rows(quick: bool = False, n_envs: int = VECTOR_ENVS, steps: int | None = None,
                n_filterpy: int | None = None, ids=FILTER_IDS, lainiotis_ids=LAINIOTIS_IDS,
                repeats: int | None = None, breakdown_ids=CLAIRVOYANT_BREAKDOWN_IDS) -> list[BenchRow]:
    """kalman-matched on ``ids`` against filterpy (``n_filterpy`` envs: 32 quick, 128 otherwise),
    then the Lainiotis bank on ``lainiotis_ids`` against kalman-matched, then the clairvoyant step
    by part on those of ``breakdown_ids`` among ``ids`` (:func:`clairvoyant_breakdown`)."""
    n_filterpy = n_filterpy if n_filterpy is not None else 32 if quick else 128
    repeats = repeats if repeats is not None else 3 if quick else 5
    rows, lainiotis, breakdown = [], [], []
    for env_id in ids:
        ep = record_episodes(env_id, n_envs, steps)
        cmp, _ = compare_with_filterpy(ep, n_filterpy, repeats)
        rows.append(cmp.row())
        if env_id in lainiotis_ids:
            lainiotis.append(lainiotis_row(ep, cmp.rate, repeats))
        if env_id in breakdown_ids:
            breakdown += clairvoyant_breakdown(ep, repeats)
    for env_id in lainiotis_ids:
        if env_id not in ids:
            ep = record_episodes(env_id, n_envs, steps)
            seconds, _ = time_estimator(make_baseline("kalman-matched", ep.task), ep, repeats, keep_means=False)
            lainiotis.append(lainiotis_row(ep, ep.n * ep.steps / seconds, repeats))
    return rows + lainiotis + breakdown


AGAINST_IDS = ("ShipEstimateRandomSea-v0", "ShipEstimateIrregular-v0")


def estimators_at(rev: str) -> types.ModuleType:
    """``baselines/estimators.py`` at the git revision ``rev`` as a module of its own."""
    root = Path(__file__).resolve().parents[1]
    src = subprocess.run(["git", "show", f"{rev}:baselines/estimators.py"], cwd=root, capture_output=True,
                         text=True, check=True).stdout
    module = types.ModuleType(f"estimators_at_{rev}")
    exec(compile(src, f"{rev}:baselines/estimators.py", "exec"), module.__dict__)  # noqa: S102
    return module


def against_rows(rev: str, n_envs: int, repeats: int) -> list[BenchRow]:
    """This checkout's clairvoyant kalman-matched against the one of revision ``rev`` on the same episodes
    (timed in turns, best of ``repeats`` each), with the largest difference of their x(k|k)."""
    theirs_module = estimators_at(rev)
    rows = []
    for env_id in AGAINST_IDS:
        ep = record_episodes(env_id, n_envs)
        task = ep.task
        ours = make_baseline("kalman-matched", task)
        theirs = theirs_module.KalmanEstimator(
            "kalman-matched", LinearGaussianModel.stack([matched_design(task)]), horizon_steps=task.horizon_steps,
            env_id=env_id, privileged=True, sea_model=task.model)
        best_ours, best_theirs = np.inf, np.inf
        for _ in range(max(1, repeats)):
            best_ours = min(best_ours, time_estimator(ours, ep, 1, keep_means=False)[0])
            best_theirs = min(best_theirs, time_estimator(theirs, ep, 1, keep_means=False)[0])
        diff = float(np.max(np.abs(time_estimator(ours, ep, 1)[1] - time_estimator(theirs, ep, 1)[1])))
        steps = ep.n * ep.steps
        rows.append(BenchRow(
            "filters", f"kalman-matched, {env_id}, clairvoyant, {ep.n} envs x {ep.steps} steps", "filter-steps/s",
            steps / best_ours, f"the same filter at revision {rev}, same episodes; max |x - x_{rev}| {diff:.1e}",
            steps / best_theirs, (">=", 5.0) if "Irregular" in env_id else None))
    return rows


def mse_data(episodes: int) -> dict:
    """Every baseline on every id, ``episodes`` evaluation episodes (default seed): position and
    velocity MSE (dB; the velocity None on Predict ids) and whether the baseline is privileged."""
    ids = list(ship_gym.ENV_IDS)
    cells = {}
    names = [n for n in BASELINE_NAMES if n not in FORECAST_BASELINE_NAMES]  # these ids score a position, not a forecast
    for name in names:
        cells[name] = {}
        for env_id in ids:
            res = evaluate(name, env_id, episodes=episodes, oracle=False)
            velocity = float(res.velocity_mse_db) if np.isfinite(res.velocity_mse_db) else None
            cells[name][env_id] = [float(res.position_mse_db), velocity, bool(res.privileged)]
    return {"episodes": episodes, "ids": ids, "baselines": names, "cells": cells}


def mse_text(mse: dict) -> str:
    """The MSE table of :func:`mse_data`, Markdown, and what the mismatched predictor loses on ShipPredict-v0."""
    ids, cells = mse["ids"], mse["cells"]
    lines = ["| baseline | " + " | ".join(ids) + " |", "| --- | " + " | ".join("---:" for _ in ids) + " |"]
    for name in mse["baselines"]:
        row = []
        for env_id in ids:
            position, velocity, privileged = cells[name][env_id]
            row.append(f"{position:.2f}" + ("" if velocity is None else f" ({velocity:.2f})") + (" *" if privileged else ""))
        lines.append(f"| {name} | " + " | ".join(row) + " |")
    lines.append("\n`*` privileged: reads the episode's true sea (clairvoyant).")
    if "ShipPredict-v0" in ids and {"kalman-mismatched", "kalman-matched", "lainiotis"} <= set(cells):
        pm = {n: cells[n]["ShipPredict-v0"][0] for n in ("kalman-mismatched", "kalman-matched", "lainiotis")}
        loss = pm["kalman-mismatched"] - pm["kalman-matched"]
        rec = (pm["kalman-mismatched"] - pm["lainiotis"]) / loss
        lines.append(f"\nShipPredict-v0: kalman-mismatched is {loss:.2f} dB worse than kalman-matched; lainiotis, "
                     f"not told the sea, recovers {100 * rec:.0f} % of it ({pm['lainiotis'] - pm['kalman-matched']:.2f} dB "
                     "above matched).")
    return "\n".join(lines) + "\n"


def render_page(data: dict) -> str:
    """The page of a run's data: the filter rows, then (unless ``--filters-only``) the MSE table."""
    about = ("Each row against an anchor measured in the same run on this machine; ratio = value / anchor value. "
             "The machines are shared and noisy: the rates vary from run to run, the MSEs do not.")
    text = page_header("Filter throughput and every baseline's MSE", data["meta"], about) + markdown_table(
        rows_from_data(data["rows"]))
    if data.get("mse"):
        text += (f"\n## Position MSE of every baseline\n\nPosition MSE in dB (the velocity MSE in brackets on "
                 f"Estimate ids), {data['mse']['episodes']} episodes of 200 steps per id from "
                 "`ship_gym.arena.evaluate` at the default evaluation seed.\n\n" + mse_text(data["mse"]))
    return text


def main(argv=None) -> int:
    as_ship_gym_process()
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="100 evaluation episodes per id, 32 filterpy envs")
    parser.add_argument("--envs", type=int, default=4096)
    parser.add_argument("--filterpy-envs", type=int, default=None, help="envs of the filterpy anchor (default 128, 32 --quick)")
    parser.add_argument("--episodes", type=int, default=None,
                        help="evaluation episodes per id of the MSE table (default 1000, 100 --quick)")
    parser.add_argument("--against", metavar="REV", default=None,
                        help="also time the clairvoyant filter of baselines/estimators.py at this git revision")
    parser.add_argument("--filters-only", action="store_true", help="skip the MSE table")
    add_page_option(parser)
    args = parser.parse_args(argv)
    check_page_option(parser, args)
    episodes = args.episodes if args.episodes is not None else 100 if args.quick else 1000
    if episodes < 1:
        parser.error("--episodes must be at least 1")
    rows = filter_rows(quick=args.quick, n_envs=args.envs, n_filterpy=args.filterpy_envs)
    if args.against:
        rows += against_rows(args.against, args.envs, 3 if args.quick else 5)
    print(format_table(rows, "filter throughput; ratio = value / anchor value"))
    data = {"meta": page_meta("filter_throughput.py", argv), "rows": rows_data(rows), "mse": None}
    if not args.filters_only:
        data["mse"] = mse_data(episodes)
        print(f"\nposition MSE in dB (velocity MSE in dB on Estimate ids), {episodes} episodes per id\n"
              + mse_text(data["mse"]))
    if args.page is not None:
        write_page(args.page, render_page(data), data)
    return 0

if __name__ == "__main__":
    raise SystemExit(main())
