"""Training the learned estimators against the environments' own simulator.

Read top to bottom: the data (:func:`collect_episodes`, rolled from the id's native vector env
with zero actions), the targets and scores, the seed's back-propagation for the paper networks
(:func:`train_paper`), truncated BPTT for the others (:func:`train_recurrent`), then :func:`train`
(the arguments of :class:`agents.config.TrainConfig`) and the CLI.

**Targets.** Estimate ids train on the true state ``info["state"] = x(k) = [q, q'](k)`` of each
observation ``z(k)``. Predict ids train on measurements only: the target of the output made
after ``z(k)`` is the future measurement ``z(k+h)`` (the seed's Simulation II: "the network does
not know the actual states"); since ``E[(y - z(k+h))^2] = E[(y - q(k+h))^2] + R`` the minimiser
is the same as for the true position. Validation always scores the true position, like the
reward: position MSE ``mean_k (q_hat(k) - q(k))^2`` over the paid steps, in dB. Forecast ids train
the GRU's Gaussian head on the proper score the env pays: minus the mean log score of the paid
forecasts ``N(m_l(k), s_l(k)^2)`` against the true positions ``q(k + l)`` (``k + l <= T - 1``,
:func:`forecast_loss`); their validation score, and the checkpoint selection, is that mean log
score on the validation episodes (nats, higher is better).

**Seeds** (:mod:`agents.config`). The training episodes of training seed ``s`` are played by the
id's vector env (256 sub-envs) reset once with ``TRAIN_SEED_BASE + s * SEED_STRIDE``, the
validation episodes (early stopping, the progress bar) by one reset with ``VALIDATION_SEED``, the
same for every run; torch and numpy draws of the run (initial weights, batch order) use ``s``
itself. A run is deterministic for its seed with single-threaded torch kernels (``threads=1``, the
default) and a fixed iteration budget (``max_seconds`` cuts by wall time).
"""

from __future__ import annotations

import argparse
import contextlib
import copy
import dataclasses
import math
import sys
import time

import gymnasium as gym
import numpy as np
import torch

from agents.checkpoints import save_checkpoint
from agents.config import (
    FORECAST_ARCHS, SEED_STRIDE, SHIP_IDS, TRAIN_SEED_BASE, VALIDATION_SEED, TrainConfig, add_train_parser,
    config_from_args, train_command,
)
from agents.estimator import LearnedEstimator
from agents.networks import build_network, count_parameters
from baselines import make_baseline
from ship_gym.data import Episodes, play_episodes
from ship_gym.errors import UserInputError
from ship_gym.forecast import LOG_STD_BOUNDS, NOMINAL_COVERAGE, interval_half_widths, log_score
from ship_gym.play import db
from ship_gym.task import TaskSpec

# ------------------------------------------------------------------------------------------ data

def task_info(env_id: str, env_kwargs: dict | None = None) -> TaskSpec:
    """The declared task of a ship id (with ``env_kwargs``): sea kind, horizon, episode length, model."""
    if env_id not in SHIP_IDS:
        raise UserInputError(f"unknown env id {env_id!r}; the learned estimators train on the ship ids "
                             f"{', '.join(SHIP_IDS)}")
    with contextlib.closing(gym.make_vec(env_id, num_envs=1, vectorization_mode="vector_entry_point",
                                         **(env_kwargs or {}))) as venv:
        task = venv.task
    if task.episode_steps is None:
        raise UserInputError(f"{env_id} has no max_episode_steps: training needs fixed-length episodes")
    return task


def collect_episodes(task: TaskSpec, n_episodes: int, seed: int, env_kwargs: dict | None = None,
                     num_envs: int = 256, reference: str | None = None, all_outputs: bool = False):
    """:func:`ship_gym.data.play_episodes` of ``task``'s id; with ``reference`` (a baseline name, bound
    to the rollout's env so that a clairvoyant filter reads its seas) also its position output
    ``q_hat (N, T)``, or with ``all_outputs`` its whole action ``(N, T, action_dim)`` float32:
    ``(episodes, q_hat)``."""
    if reference is None:
        return play_episodes(task.env_id, n_episodes, seed, env_kwargs, num_envs)
    ep, actions = play_episodes(task.env_id, n_episodes, seed, env_kwargs, num_envs,
                          make_estimator=lambda venv: make_baseline(reference, venv))
    if all_outputs:
        return ep, actions[:, : task.episode_steps].astype(np.float32)
    return ep, actions[..., task.scored_action].astype(float)


def targets(task: TaskSpec, ep: Episodes, teacher: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Training targets and mask ``(N, T, out_dim)``, ``(N, T)`` for the T action steps.

    Estimate: ``x(k)``. Predict: ``z(k+h)`` (measurements only), masked where ``k + h >= T``
    (those predictions are never paid). With ``teacher`` (a filter's actions on the same episodes,
    ``(N, T, out_dim)``): those actions, under the same mask (distillation). A teacher that is
    the conditional mean given the measurements and possibly more, ``E[x | z, ...]``, has the
    same minimiser among functions of the measurements as ``x`` itself (the tower rule), with
    the noise ``x - E[x | z, ...]`` taken out of the targets: ``bayes`` (``E[x | z]``) takes
    all of it out, the clairvoyant ``kalman-matched`` (``E[x | z, sea]``) all but the sea's part."""
    T, h = task.episode_steps, task.horizon_steps
    mask = np.zeros((ep.n, T), dtype=bool)
    mask[:, : T - h] = True
    if teacher is not None:
        if teacher.shape != (ep.n, T) + task.action_shape:
            raise ValueError(f"teacher outputs must have shape {(ep.n, T) + task.action_shape}, got {teacher.shape}")
        return np.ascontiguousarray(teacher, dtype=np.float32), mask
    if h == 0:
        return ep.states[:, :T].astype(np.float32), mask
    y = np.zeros((ep.n, T, 1), dtype=np.float32)
    y[:, : T - h] = ep.z[:, h:T]
    return y, mask


def forecast_targets(task: TaskSpec, states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The truths and the paid mask of the forecasts of a Forecast id, ``(N, T, L + 1)`` each:
    ``y[:, k, l] = q(k + l)`` from the true states ``(N, T + 1, S)`` (``info["state"]``), paid
    where ``k + l <= T - 1`` (the forecasts whose truth lies beyond the episode are never paid)."""
    T, L = task.episode_steps, task.lead_steps
    q = states[:, :T, task.scored_state].astype(np.float32)
    padded = np.concatenate([q, np.zeros((q.shape[0], L), dtype=np.float32)], axis=1)
    y = np.lib.stride_tricks.sliding_window_view(padded, L + 1, axis=1)[:, :T]
    mask = np.arange(T)[:, None] + np.arange(L + 1)[None, :] < T
    return np.ascontiguousarray(y), np.broadcast_to(mask, y.shape).copy()


def forecast_loss(out: torch.Tensor, y: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Minus the mean log score of the paid forecasts, nats: for outputs ``out (..., 2 (L + 1))``
    (means, then log standard deviations), truths ``y (..., L + 1)`` and the paid ``mask``::

        loss = -(1 / |paid|) sum_{(k, l) paid} [-log(2 pi)/2 - log s_l(k) - (q(k + l) - m_l(k))^2 / (2 s_l(k)^2)],

    ``log s`` clipped to :data:`~ship_gym.forecast.LOG_STD_BOUNDS` as
    :func:`ship_gym.forecast.log_score` clips it."""
    n = y.shape[-1]
    mean, log_std = out[..., :n], torch.clamp(out[..., n:], *LOG_STD_BOUNDS)
    u = (y - mean) * torch.exp(-log_std)
    score = -0.5 * math.log(2.0 * math.pi) - log_std - 0.5 * u * u
    mask = mask.to(score.dtype)
    return -(score * mask).sum() / mask.sum()


def forecast_metrics(task: TaskSpec, ep: Episodes, forecasts: np.ndarray) -> dict:
    """The scores of forecasts ``(N, T, 2, L + 1)`` on episodes ``ep`` over the paid ``(k, l)``:
    ``log_score`` the mean over all of them (minus the training loss), ``log_score_over_leads``
    the mean over leads of each lead's mean, ``log_score_per_lead``, ``rmse_per_lead``,
    ``coverage`` per nominal level (mean over leads) and ``calibration_error_points``
    ``= 100 mean_{p, l} |coverage_l(p) - p|`` over the central 50 % and 90 % intervals."""
    y, mask = forecast_targets(task, ep.states)
    mean, log_std = forecasts[:, :, 0].astype(float), forecasts[:, :, 1].astype(float)
    score = log_score(y, mean, log_std)
    paid = mask.sum(axis=(0, 1))
    per_lead = np.where(mask, score, 0.0).sum(axis=(0, 1)) / paid
    rmse = np.sqrt(np.where(mask, (y - mean) ** 2, 0.0).sum(axis=(0, 1)) / paid)
    u = np.abs(y - mean) * np.exp(-np.clip(log_std, *LOG_STD_BOUNDS))
    cover = np.array([np.where(mask, u <= zp, False).sum(axis=(0, 1)) / paid for zp in interval_half_widths()])
    nominal = np.asarray(NOMINAL_COVERAGE)[:, None]
    return {"log_score": float(score[mask].mean()), "log_score_over_leads": float(per_lead.mean()),
            "log_score_per_lead": [round(float(v), 4) for v in per_lead],
            "rmse_per_lead": [round(float(v), 4) for v in rmse],
            "coverage": {f"{p:g}": round(float(c.mean()), 4) for p, c in zip(NOMINAL_COVERAGE, cover)},
            "calibration_error_points": float(100 * np.abs(cover - nominal).mean())}


def climatology_log_score(task: TaskSpec, ep: Episodes) -> float:
    """The mean log score of the climatological forecast ``N(0, Var q)`` on episodes ``ep``,
    ``-log(2 pi e Var q) / 2`` with ``Var q = mean q(k)^2`` over their steps: the skill-free anchor."""
    var = float(np.mean(ep.states[:, : task.episode_steps, task.scored_state] ** 2))
    return -0.5 * math.log(2.0 * math.pi * math.e * var)


def position_mse(task: TaskSpec, ep: Episodes, q_hat: np.ndarray) -> float:
    """Position MSE over the paid steps: ``mean (q_hat(k) - q(k+h))^2``, ``q_hat (N, T)``."""
    T, h = task.episode_steps, task.horizon_steps
    err = q_hat[:, : T - h] - ep.states[:, h:T, 0]
    return float(np.mean(err**2))


# ------------------------------------------------------------------- networks and their scales

def make_network(cfg: TrainConfig, task: TaskSpec, ep: Episodes):
    """The network of ``cfg.arch`` for ``task`` with normalisation scales from the training data."""
    z_scale = float(ep.z[:, : task.episode_steps].std())
    if task.forecasts:  # the forecast head's one scale: the position's
        y_scale = ep.states[:, : task.episode_steps, task.scored_state].std(keepdims=True)
    elif task.horizon_steps == 0:
        y_scale = ep.states[:, : task.episode_steps].reshape(-1, 2).std(axis=0)
    else:
        y_scale = np.array([z_scale])
    kwargs = {"z_scale": z_scale, "y_scale": [float(v) for v in np.ravel(y_scale)]}
    m = task.model
    if cfg.arch == "gru":
        kwargs.update(hidden=cfg.hidden, layers=cfg.layers, n_time=cfg.n_time, dt=m.dt)
        if task.forecasts:  # only then: the other checkpoints keep their kwargs
            kwargs.update(lead_steps=task.lead_steps)
    elif cfg.arch in ("kalmannet", "linear-filter"):
        xs = ep.states[:, : task.episode_steps].reshape(-1, 2).std(axis=0)
        kwargs.update(ship=[m.a, m.b, m.c], dt=m.dt, horizon=task.horizon_steps, n_waves=cfg.n_waves,
                      x_scale=[float(xs[0]), float(xs[1])] + [1.0] * (2 * cfg.n_waves), gain_bound=cfg.gain_bound)
        if cfg.arch == "kalmannet":
            kwargs.update(hidden=cfg.hidden, feature_clip=cfg.feature_clip)
            if cfg.output_adapt:  # only then: the checkpoints without it keep their kwargs
                kwargs.update(output_adapt=cfg.output_adapt)
        else:
            kwargs.update(n_gains=task.episode_steps)
    return build_network(cfg.arch, math.prod(task.action_shape), **kwargs), kwargs


def _outputs(net, z: np.ndarray, chunk: int = 1024) -> np.ndarray:
    """Outputs ``(N, T, out_dim)`` float32 of ``net`` on whole episodes ``z (N, T, 1)``."""
    out = []
    with torch.no_grad():
        for i in range(0, z.shape[0], chunk):
            zz = torch.from_numpy(np.ascontiguousarray(z[i:i + chunk]))
            y, _ = net(zz, net.initial_state(zz.shape[0]))
            out.append(y.numpy())
    return np.concatenate(out)


def forecasts_of(net, task: TaskSpec, ep: Episodes) -> np.ndarray:
    """The forecasts ``(N, T, 2, L + 1)`` of a network with a forecast head on episodes ``ep``."""
    y = _outputs(net, ep.z[:, : task.episode_steps])
    return y.reshape(y.shape[:2] + (2, task.lead_steps + 1))


def validation_loss(net, task: TaskSpec, ep: Episodes) -> float:
    """What a run minimises on the validation episodes ``ep``: the position MSE in dB, on a Forecast
    id minus the mean log score (nats); inf where it is not finite."""
    if task.forecasts:
        val = -forecast_metrics(task, ep, forecasts_of(net, task, ep))["log_score"]
    else:
        val = db(position_mse(task, ep, _outputs(net, ep.z[:, : task.episode_steps])[..., 0].astype(float)))
    return val if math.isfinite(val) else math.inf


def val_metrics(task: TaskSpec, val: float, reference: float) -> dict:
    """A checkpoint's validation metrics: the score ``val`` (position MSE in dB, or on a Forecast
    id the mean log score) beside the reference's (kalman-matched, or the climatology)."""
    if task.forecasts:
        return {"val_log_score": round(val, 4), "climatology_val_log_score": round(reference, 4)}
    return {"val_position_mse_db": round(val, 4), "kalman_matched_val_db": round(reference, 4),
            "gap_db": round(val - reference, 4)}


# -------------------------------------------------------- the seed's back-propagation procedure

PAPER_TASKS = {
    "paper-rmlp": (False, "paper-rmlp is the seed's state estimator (Simulation I): train it on an Estimate id"),
    "paper-tdl": (True, "paper-tdl is the seed's predictor (Simulation II): train it on a Predict id"),
}
"""Whether each of the seed's networks predicts (trains on a Predict id), and the error otherwise."""


def train_paper(cfg: TrainConfig, task: TaskSpec, net, record: Episodes, log=print) -> dict:
    """The seed's procedure (Section III, Simulations I and II), full batch over the record.

    The training set is the first ``paper_pairs`` (150) steps of one simulated episode, a
    separate record from the test data. Plain back-propagation with momentum (full batch) on the
    training error, the mean squared error per output in normalised units::

        E = 1 / (P n_out) sum_p |y~_p - t~_p|^2,   dW(n) = -eta dE/dW + alpha dW(n-1),

    with eta, alpha = 0.005, 0.2 (rmlp) or 0.001, 0.1 (tdl); one pass over the training set =
    one update. Training stops when E < 0.01 or after 5000 passes. (The summed pattern error
    ``sum_p 1/2 |y - t|^2`` diverges at eta = 0.005 on these 150 pairs, and per-pattern online
    updates would be 750 000 sequential steps: the mean keeps eta as the seed gives it.)

    paper-rmlp: pairs ``(z(k), x(k))``, the true state is the target. Its second input, the
    previous network output, is the network's own output at k-1 from the previous pass (a
    Jordan network trained without unrolling: the fed-back value is treated as an input, plain
    back-propagation, and at convergence it is exactly the recurrent network's own output).
    paper-tdl: inputs ``z(k..k-4)``, target the future measurement ``z(k+h)`` -- measurements only.
    """
    P = cfg.paper_pairs
    T, h = task.episode_steps, task.horizon_steps
    if net.arch == "paper-rmlp":
        if P > T:
            raise UserInputError(f"paper_pairs={P} exceeds the episode length {T}")
        lr = 0.005 if cfg.paper_lr is None else cfg.paper_lr
        mom = 0.2 if cfg.paper_momentum is None else cfg.paper_momentum
        z = torch.from_numpy(record.z[:1, :P].copy())
        t = torch.from_numpy(record.states[:1, :P].astype(np.float32)) / net.y_scale
    else:
        taps = net.taps
        if P + taps - 1 + h > T + 1:
            raise UserInputError(f"paper_pairs={P} with {taps} taps and horizon {h} exceeds the episode length {T}")
        lr = 0.001 if cfg.paper_lr is None else cfg.paper_lr
        mom = 0.1 if cfg.paper_momentum is None else cfg.paper_momentum
        zrec = torch.from_numpy(record.z[:1, : P + taps - 1 + h].copy())
        win = net.windows(zrec[:, taps - 1: taps - 1 + P], (zrec[:, : taps - 1] / net.z_scale)[..., 0].flip(-1))
        t = zrec[:, taps - 1 + h: taps - 1 + h + P] / net.z_scale
    opt = torch.optim.SGD(net.parameters(), lr=lr, momentum=mom, dampening=0.0)
    feedback = torch.zeros(1, P, 1)
    stop, passes, err = "max_passes", 0, float("nan")
    for passes in range(1, cfg.paper_max_passes + 1):
        y = net.forward_feedback(z, feedback) if net.arch == "paper-rmlp" else net.mlp(win)
        loss = ((y - t) ** 2).mean()
        err = float(loss.detach())
        if err < cfg.paper_tolerance:
            stop = "tolerance"
            break
        opt.zero_grad()
        loss.backward()
        opt.step()
        if net.arch == "paper-rmlp":
            feedback = torch.cat([torch.zeros(1, 1, 1), y.detach()[:, :-1, :1]], dim=1)
        if not math.isfinite(err):
            raise RuntimeError(f"{net.arch} training diverged at pass {passes}")
    log(f"{net.arch}: stopped by {stop} after {passes} passes, training error {err:.4g}")
    return {"passes": passes, "stop_reason": stop, "train_error": err, "lr": lr, "momentum": mom, "pairs": P}


# --------------------------------------------------------------- truncated BPTT (gru, kalmannet)

class _BudgetBar:
    """A progress bar over whichever limit will end the run: ``max_iters`` batches, or the
    ``max_seconds`` wall-time budget when, at the rate so far, the iterations would outlast it
    (then its total is the budget in seconds)."""

    def __init__(self, bar, max_iters: int, max_seconds: float):
        self.bar, self.max_iters, self.max_seconds = bar, max_iters, max_seconds
        self.by_time = False

    def update(self, it: int, elapsed: float) -> None:
        by_time = elapsed / it * self.max_iters > self.max_seconds
        if by_time != self.by_time:
            self.by_time = by_time
            self.bar.reset(total=self.max_seconds if by_time else self.max_iters)
            self.bar.unit = "s" if by_time else "it"
            self.bar.bar_format = ("{l_bar}{bar}| {n:.0f}/{total:.0f} s of budget [{elapsed}<{remaining}{postfix}]"
                                   if by_time else None)
        value = min(elapsed, self.max_seconds) if by_time else it
        self.bar.update(value - self.bar.n)


def train_recurrent(cfg: TrainConfig, task: TaskSpec, net, train_ep: Episodes, val_ep: Episodes,
                    kf_val_db: float, rng: np.random.Generator, on_validation=None, teacher=None) -> dict:
    """Adam on the normalised MSE, truncated BPTT over ``cfg.bptt``-step chunks of whole episodes.

    Loss of a chunk: ``mean_{k, o} ((y_o(k) - t_o(k)) / s_o)^2`` over the unmasked steps, the
    recurrent state carried (detached) from chunk to chunk. Every ``eval_every`` batches the
    validation position MSE is measured; the best weights are kept, the learning rate halves
    after ``patience // 3`` evaluations without improvement and training stops after
    ``patience`` (or ``max_iters`` / ``max_seconds``). ``on_validation(record, best_state, history)``,
    if given, is called after every validation with the round's ``record`` (iteration, seconds, loss,
    validation and best validation MSE in dB, the best round's iteration), the best weights so far
    and the rounds so far (the returned ``history``).
    ``teacher``: the targets are these outputs of a filter on the training episodes (:func:`targets`).

    On a Forecast id the loss of a chunk is :func:`forecast_loss` and the validation score the mean
    log score (the record's ``val_log_score``, ``best_val_log_score``); ``kf_val_db`` is then the
    reference shown beside it, the climatology's log score.
    """
    from tqdm import tqdm

    forecasting = task.forecasts  # train() refused a teacher there
    y_all, m_all = (train_ep.states, None) if forecasting else targets(task, train_ep, teacher)
    z_all = train_ep.z[:, : task.episode_steps]
    scale = net.y_scale.detach().clone()
    opt = torch.optim.Adam(net.parameters(), lr=cfg.lr)
    best, best_state, best_it, bad, running, skipped = math.inf, None, 0, 0, None, 0
    history = []
    t0 = time.perf_counter()
    bar = _BudgetBar(tqdm(total=cfg.max_iters, disable=not cfg.progress, dynamic_ncols=True, mininterval=1.0,
                          desc=f"{cfg.arch} {task.env_id}", unit="it"), cfg.max_iters, cfg.max_seconds)
    stop, it = "max_iters", 0
    for it in range(1, cfg.max_iters + 1):
        idx = rng.choice(train_ep.n, size=min(cfg.batch_size, train_ep.n), replace=False)
        z = torch.from_numpy(z_all[idx])
        if forecasting:  # the truths of a batch's forecasts, (B, T, L + 1), built per batch
            y, m = (torch.from_numpy(a) for a in forecast_targets(task, y_all[idx]))
        else:
            y, m = torch.from_numpy(y_all[idx]), torch.from_numpy(m_all[idx]).float()
        state = net.initial_state(len(idx))
        net.train()
        for c0 in range(0, task.episode_steps, cfg.bptt):
            sl = slice(c0, c0 + cfg.bptt)
            mk = m[:, sl]
            out, state = net(z[:, sl], state)
            state = state.detach()
            if mk.sum() == 0:
                continue
            if forecasting:
                loss = forecast_loss(out, y[:, sl], mk)
            else:
                loss = ((((out - y[:, sl]) / scale) ** 2).mean(-1) * mk).sum() / mk.sum()
            if not torch.isfinite(loss):
                skipped += 1
                state = net.initial_state(len(idx)) if not torch.isfinite(state).all() else state
                continue
            opt.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(net.parameters(), cfg.grad_clip)
            opt.step()
            running = float(loss.detach()) if running is None else 0.98 * running + 0.02 * float(loss.detach())
        elapsed = time.perf_counter() - t0
        bar.update(it, elapsed)
        if it % cfg.eval_every == 0 or elapsed > cfg.max_seconds:
            net.eval()
            val = validation_loss(net, task, val_ep)
            history.append((it, round(elapsed, 1), running, -val if forecasting else val))
            if val < best - 1e-4:
                best, best_it, bad = val, it, 0
                best_state = {k: v.detach().clone() for k, v in net.state_dict().items()}
            else:
                bad += 1
                if bad % max(1, cfg.patience // 3) == 0:
                    for g in opt.param_groups:
                        g["lr"] *= 0.5
            if forecasting:
                bar.bar.set_postfix_str(f"val log score {-val:.4f} nats (best {-best:.4f}, climatology {kf_val_db:.4f}) "
                                        f"loss {running:.4f}")
                record = {"val_log_score": -val, "best_val_log_score": -best}
            else:
                bar.bar.set_postfix_str(f"val MSE {val:.3f} dB (best {best:.3f}, kalman-matched {kf_val_db:.3f}) loss {running:.4f}")
                record = {"val_position_mse_db": val, "best_val_position_mse_db": best}
            if on_validation is not None:
                on_validation({"iteration": it, "seconds": round(elapsed, 1), "loss": running, **record,
                               "best_iteration": best_it}, best_state, history)
            if bad >= cfg.patience:
                stop = "early_stopping"
                break
        if elapsed > cfg.max_seconds:
            stop = "max_seconds"
            break
    bar.bar.close()
    if best_state is None:
        raise RuntimeError(f"{cfg.arch} on {task.env_id}: no finite validation result in {it} iterations")
    net.load_state_dict(best_state)
    net.eval()
    return {"iterations": it, "best_iteration": best_it, "stop_reason": stop, "skipped_batches": skipped, "train_seconds": round(time.perf_counter() - t0, 1),
            "history": history}


# ------------------------------------------------------------------------------------- train()

def train(arch: str | TrainConfig = "gru", env_id: str | None = None, seed: int | None = None, *,
          log=print, on_validation=None, **overrides) -> LearnedEstimator:
    """Train an architecture on an id and return the :class:`LearnedEstimator`.

    ``train("gru", "ShipEstimate-v0", 0, max_seconds=60)`` (any :class:`TrainConfig` field as a
    keyword) or ``train(TrainConfig(...))``. Writes the checkpoint when ``save`` is set.

    ``on_validation(record, save)``, if given, is called after every validation round of a gru or
    kalmannet run (the paper networks have none): ``record`` as :func:`train_recurrent` gives it,
    ``save(stem)`` writes the best weights so far as a checkpoint at ``stem`` (the files ``save``
    writes at the end, with the metrics of the run so far). A hyperparameter search reports and
    checkpoints through it.
    """
    cfg = arch if isinstance(arch, TrainConfig) else TrainConfig(arch=arch)
    overrides.update({k: v for k, v in (("env_id", env_id), ("seed", seed)) if v is not None})
    unknown = set(overrides) - {f.name for f in dataclasses.fields(TrainConfig)}
    if unknown:
        raise UserInputError(f"unknown training argument(s): {', '.join(sorted(unknown))}")
    cfg = dataclasses.replace(cfg, **overrides)
    cfg.validate()
    torch.set_num_threads(cfg.threads)
    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    t_start = time.perf_counter()
    task = task_info(cfg.env_id, cfg.env_kwargs)
    if cfg.output_adapt and not task.horizon_steps:
        raise UserInputError(f"output_adapt corrects the prediction row: {cfg.env_id} is an Estimate id")
    if task.forecasts and cfg.arch not in FORECAST_ARCHS:  # before any data
        raise UserInputError(f"{cfg.arch} has no forecast head: on {cfg.env_id} train {', '.join(FORECAST_ARCHS)}")
    if task.forecasts and cfg.teacher is not None:
        raise UserInputError(f"a forecast head trains on the true positions: no teacher on {cfg.env_id}")
    if cfg.arch in PAPER_TASKS and bool(task.horizon_steps) != PAPER_TASKS[cfg.arch][0]:  # before any data or line
        raise UserInputError(PAPER_TASKS[cfg.arch][1])
    paper = cfg.arch.startswith("paper-")
    n_train = 1 if paper else cfg.train_episodes
    train_seed = TRAIN_SEED_BASE + cfg.seed * SEED_STRIDE
    collected = collect_episodes(task, n_train, train_seed, cfg.env_kwargs, reference=cfg.teacher, all_outputs=True)
    train_ep, teacher = (collected, None) if cfg.teacher is None else collected
    if task.forecasts:  # the reference beside the validation score: the skill-free climatology
        val_ep = collect_episodes(task, cfg.val_episodes, VALIDATION_SEED, cfg.env_kwargs)
        kf_val = climatology_log_score(task, val_ep)
        reference = f"climatology validation log score {kf_val:.4f} nats"
    else:
        val_ep, q_kf = collect_episodes(task, cfg.val_episodes, VALIDATION_SEED, cfg.env_kwargs, reference="kalman-matched")
        kf_val = db(position_mse(task, val_ep, q_kf))
        reference = f"kalman-matched validation {kf_val:.3f} dB"
    net, net_kwargs = make_network(cfg, task, train_ep)
    log(f"{cfg.arch} on {cfg.env_id}: {count_parameters(net)} parameters, {train_ep.n} training / {val_ep.n} "
        f"validation episodes (data {time.perf_counter() - t_start:.1f} s); {reference}")
    name = f"{cfg.arch}-{cfg.env_id}"

    command = train_command(cfg)

    def checkpoint_config(info: dict) -> dict:  # the JSON beside the weights
        return {"arch": cfg.arch, "env_id": cfg.env_id, "out_dim": net.out_dim, "net_kwargs": net_kwargs,
                "seed": cfg.seed, "metrics": {k: v for k, v in info.items() if k != "history"},
                "history": info.get("history", []), "train_config": dataclasses.asdict(cfg),
                "seeds": {"train_env_seeds": [train_seed, n_train],
                          "validation_env_seeds": [VALIDATION_SEED, cfg.val_episodes]},
                "torch": torch.__version__, **({"command": command} if command else {})}

    hook = None
    if on_validation is not None:
        def hook(record, best_state, history):
            def save(stem):
                if best_state is None:
                    raise ValueError("no finite validation result yet: no weights to save")
                best = copy.deepcopy(net)
                best.load_state_dict(best_state)
                best_val = record["best_val_log_score" if task.forecasts else "best_val_position_mse_db"]
                save_checkpoint(stem, best, checkpoint_config({
                    "iterations": record["iteration"], "best_iteration": record["best_iteration"],
                    "stop_reason": "running", "history": list(history), **val_metrics(task, best_val, kf_val)}))

            on_validation(record, save)

    if paper:
        info = train_paper(cfg, task, net, train_ep, log=log)
        net.eval()
    else:
        info = train_recurrent(cfg, task, net, train_ep, val_ep, kf_val, rng, on_validation=hook, teacher=teacher)
    if task.forecasts:
        scores = forecast_metrics(task, val_ep, forecasts_of(net, task, val_ep))
        val = scores["log_score"]
        info.update(val_log_score_over_leads=round(scores["log_score_over_leads"], 4), val_coverage=scores["coverage"],
                    val_calibration_error_points=round(scores["calibration_error_points"], 3),
                    val_log_score_per_lead=scores["log_score_per_lead"], val_rmse_per_lead=scores["rmse_per_lead"])
        summary = (f"validation log score {val:.4f} nats (over leads {scores['log_score_over_leads']:.4f}), "
                   f"climatology {kf_val:.4f}; coverage {scores['coverage']}, "
                   f"calibration error {scores['calibration_error_points']:.2f} points")
    else:
        val = validation_loss(net, task, val_ep)
        summary = f"validation position MSE {val:.3f} dB, kalman-matched {kf_val:.3f} dB (gap {val - kf_val:+.3f} dB)"
    info.update(val_metrics(task, val, kf_val), total_seconds=round(time.perf_counter() - t_start, 1))
    log(f"{cfg.arch} on {cfg.env_id}: {summary}, {info['total_seconds']} s")
    config = checkpoint_config(info)
    if cfg.save:
        save_checkpoint(cfg.save, net, config)
        log(f"saved {cfg.save}.pt / .json")
    return LearnedEstimator(net, cfg.env_id, name=name, config=config)


# ------------------------------------------------------------------------------------------- CLI

def run_train(args, on_validation=None) -> int:
    """``ship-gym train``: the checkpoint stem is checked before any training (nothing is overwritten
    without ``--force``). ``on_validation``: as :func:`train`'s."""
    try:
        train(config_from_args(args), on_validation=on_validation)
    except UserInputError as exc:  # a bug stays a traceback
        print(f"ship-gym train: error: {exc}", file=sys.stderr)
        return 2
    return 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m agents.training")
    sub = parser.add_subparsers(dest="command", required=True)
    add_train_parser(sub).set_defaults(func=run_train)
    args = parser.parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    raise SystemExit(main())
