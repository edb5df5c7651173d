"""The leaderboard's runs as Ray tasks: ``ship-gym leaderboard --backend ray [--address ADDRESS]``.

Ray is an optional extra (``pip install 'ship-gym[ray]'``); without it this module imports, and
:func:`require_ray` says what to install.

:class:`RayRuns` is the Ray runner of :mod:`ship_gym.arena.runs`: every run of the leaderboard's
plan is submitted at once as one Ray task (one CPU) that runs it on a worker
(:func:`~ship_gym.arena.runs.run_one`, its failure carried back as the run's error), and the
outcomes come back in the plan's order, as every runner's: the same rows, bit for bit, but for the
timing columns. A run of more than :data:`~ship_gym.arena.evaluation.EVAL_BATCH`
episodes is split into its batches, one task each:

* The episodes of a run are fixed by ``(seed, num_envs)``: the vector env of ``num_envs =
  EVAL_BATCH`` sub-environments is reset once with ``seed`` and batch ``r`` is what its NEXT_STEP
  autoreset starts after ``r`` batches of ``T`` steps. The simulator's random draws do not depend
  on the actions, so the driver steps one env through the run with zero actions (the env alone:
  a few per cent of a rollout) and ships it, pickled, at the start of every batch
  (:func:`batch_starts`); the task unpickles it, takes the autoreset step and rolls the batch with
  the arena's own :func:`~ship_gym.arena.evaluation.rollout`.
* :func:`combine_batches` joins the batches' scores: the per-episode errors and rewards are
  concatenated (the values the local run holds, in its order) and the per-step sums added in
  batch order, as one process adds them, so every number -- the tables' and the figures' curves
  -- is the local run's, bit for bit.
* Only entrants whose output on an episode does not depend on the episodes run before it are
  split: the baselines and shipped agents (their state restarts at ``episode_start``) but
  ``bayes``, whose particles come from a random stream that counts every predict call of the run.
  User entrants are never split: arbitrary code may learn across episodes.

User entrants keep their sealing as on every runner (:mod:`ship_gym.arena.runs`): the task starts
their sandboxed worker; their time limit applies per task.
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import pickle
from typing import NamedTuple

import numpy as np

from ship_gym.arena.entrants import Entrant
from ship_gym.arena.evaluation import EVAL_BATCH, EvaluationResult, Score, make_vector_env, rollout
from ship_gym.arena.runs import DriverPlace, Outcome, Run, Runner, attempt, driver_place, failure_text, run_one
from ship_gym.errors import UserInputError
from ship_gym.threads import as_ship_gym_process, one_thread

EXTRA = "pip install 'ship-gym[ray]'"

UNSPLIT = frozenset({"bayes"})
"""Entrants whose output on an episode depends on the episodes before it in the run: their runs
are never split into batches (bayes draws its particles from a stream that counts the run's
predict calls, so a batch started afresh would draw other particles)."""


def require_ray(what: str = "this"):
    """The ``ray`` module; ImportError naming the extra when Ray is not installed."""
    try:
        import ray
    except ImportError:
        raise ImportError(f"{what} needs Ray: {EXTRA}") from None
    return ray


@contextlib.contextmanager
def ray_session(address: str | None = None, what: str = "--backend ray"):
    """Ray for one command: the cluster at ``address`` (default: the environment's ``RAY_ADDRESS``),
    else a local Ray on this machine's cores, started here and stopped at the end. A Ray already
    initialised in this process is used as it is (and left running)."""
    ray = require_ray(what)
    if ray.is_initialized():
        yield ray
        return
    address = address or os.environ.get("RAY_ADDRESS") or "local"
    _check_reachable(address)
    options = {"include_dashboard": False} if address == "local" else {}
    try:
        ray.init(address=address, logging_level=logging.WARNING, **options)
    except (ConnectionError, RuntimeError) as exc:
        raise UserInputError(f"cannot start or reach Ray at {address}: {_first_line(exc)}") from None
    try:
        yield ray
    finally:
        ray.shutdown()


def _check_reachable(address: str, timeout: float = 5.0) -> None:
    """ValueError when ``HOST:PORT`` (or ``ray://HOST:PORT``) takes no connection: Ray itself
    would retry for minutes before it gives up."""
    import socket

    host, sep, port = address.removeprefix("ray://").rpartition(":")
    if not sep or not port.isdigit() or not host:
        return  # "local", "auto" or a name Ray resolves itself
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=timeout).close()
    except OSError as exc:
        raise UserInputError(f"cannot reach Ray at {address}: {exc.strerror or exc}") from None


def _first_line(exc: BaseException) -> str:
    lines = str(exc).strip().splitlines()
    return lines[0] if lines else type(exc).__name__


# -- batches of a run ------------------------------------------------------------------------------

def batch_sizes(episodes: int) -> list[int]:
    """The episodes of each batch of a run: ``EVAL_BATCH`` each, the rest in the last."""
    n = min(episodes, EVAL_BATCH)
    return [min(n, episodes - start) for start in range(0, episodes, n)]


def splits(entrant: Entrant) -> bool:
    """Whether the runs of ``entrant`` may be split into batches (module docstring)."""
    return not entrant.sealed and entrant.kind in ("baseline", "agent") and entrant.name not in UNSPLIT


def batch_starts(env_id: str, episodes: int, seed: int):
    """The vector env of a run of ``episodes`` episodes at the start of each batch after the first,
    pickled: the state after ``r`` batches of ``T`` zero-action steps (and the ``r - 1`` autoreset
    steps between them), from which batch ``r``'s autoreset step starts its episodes. Yields them one
    by one (the driver ships each as it comes)."""
    sizes = batch_sizes(episodes)
    venv = make_vector_env(env_id, min(episodes, EVAL_BATCH))
    try:
        steps = venv.task.episode_steps
        zeros = np.zeros((venv.num_envs,) + venv.task.action_shape, dtype=np.float32)
        venv.reset(seed=seed)
        for r in range(1, len(sizes)):
            for _ in range(steps + (r > 1)):  # batch r - 1: its autoreset step (from the second on), its T steps
                venv.step(zeros)
            yield pickle.dumps(venv, protocol=pickle.HIGHEST_PROTOCOL)
    finally:
        venv.close()


class _BatchEnv:
    """A run's vector env at the start of one batch, for :func:`rollout`: ``reset(seed)`` resets it
    (the first batch) or takes the autoreset step that starts the batch's episodes."""

    def __init__(self, venv, resumed: bool):
        self.venv, self.resumed = venv, resumed

    def __getattr__(self, name):
        return getattr(self.venv, name)

    def reset(self, seed=None, options=None):
        if not self.resumed:
            return self.venv.reset(seed=seed)
        obs, _, _, _, info = self.venv.step(np.zeros((self.num_envs,) + self.venv.task.action_shape, dtype=np.float32))
        return obs, info


class Batch(NamedTuple):
    """One batch of a run: its result over its episodes."""

    result: EvaluationResult


def run_batch(entrant: Entrant, env_id: str, episodes: int, seed: int, keep_trace: bool, start: bytes | None) -> Batch:
    """Roll ``entrant`` over one batch of ``episodes`` episodes: from ``reset(seed)`` when ``start``
    is None (the first batch), else from the pickled env of :func:`batch_starts`."""
    venv = pickle.loads(start) if start is not None else make_vector_env(env_id, min(episodes, EVAL_BATCH))
    try:
        task = venv.task
        estimator = entrant.build(task)
        with one_thread():
            result = rollout(estimator, _BatchEnv(venv, resumed=start is not None), task, episodes, seed, keep_trace)
        result.entrant = entrant.name
        return Batch(result)
    finally:
        venv.close()


def combine_batches(batches: list[Batch]) -> EvaluationResult:
    """One run's result from its batches in order (module docstring): their scores merged
    (:meth:`~ship_gym.arena.evaluation.Score.merge`), read out as one process reads them."""
    first = batches[0].result
    score = Score(first.score.task)
    for batch in batches:
        score.merge(batch.result.score)
    result = score.result(first.entrant, first.seed, first.num_envs, first.privileged)
    result.trace = first.trace
    return result


# -- the tasks -----------------------------------------------------------------------------------

def _ray_task(run: Run, episodes: int, seed: int, keep_trace: bool, driver: DriverPlace, start: bytes | None = None,
              batched: bool = False) -> Outcome:
    """A Ray task: one run (:func:`~ship_gym.arena.runs.run_one`) or, ``batched``, one batch of one
    run (:func:`run_batch`), its numerical libraries on one thread each (:mod:`ship_gym.threads`)."""
    as_ship_gym_process()
    if batched:
        entrant = run.entrant
        return attempt(entrant, driver, lambda: run_batch(entrant, run.task.env_id, episodes, seed, keep_trace, start))
    return run_one(run, episodes, seed, keep_trace, driver)


def joined(parts: list[Outcome]) -> Outcome:
    """A run's outcome from its tasks' outcomes (one run, or the batches of a split run, in
    order): the first failure, else the batches joined by :func:`combine_batches`; its seconds
    those of all its tasks."""
    seconds = sum(part.seconds for part in parts)
    failed = [part.error for part in parts if part.error]
    if failed:
        return Outcome(None, failed[0], seconds)
    result = combine_batches([part.result for part in parts]) if len(parts) > 1 else parts[0].result
    return Outcome(result, "", seconds)


class RayRuns(Runner):
    """The runs as Ray tasks on the cluster at ``address`` (:func:`ray_session`; module docstring).
    :meth:`close` cancels what is left and stops a Ray this object started."""

    def __init__(self, address: str | None = None):
        self.address = address
        self._session = contextlib.ExitStack()
        self.ray = None
        self.pending: list = []

    def outcomes(self, runs, episodes, seed, keep_trace):
        self.ray = ray = self._session.enter_context(ray_session(self.address))
        task = ray.remote(num_cpus=1)(_ray_task)
        driver = driver_place()
        sizes = batch_sizes(episodes)
        starts = {}  # the current id's batch starts in the object store (every split entrant of the id shares them)
        for run in runs:
            env_id = run.task.env_id
            if len(sizes) > 1 and splits(run.entrant):
                if env_id not in starts:
                    starts = {env_id: [None] + [ray.put(s) for s in batch_starts(env_id, episodes, seed)]}
                refs = [task.remote(run, m, seed, keep_trace and r == 0, driver, starts[env_id][r], True)
                        for r, m in enumerate(sizes)]
            else:
                refs = [task.remote(run, episodes, seed, keep_trace, driver)]
            self.pending.append(refs)
        while self.pending:
            refs = self.pending.pop(0)
            try:
                parts = ray.get(refs)
            except Exception as exc:  # noqa: BLE001  (a task that Ray lost: this run's error row)
                yield Outcome(None, failure_text(exc), math.nan)
            else:
                yield joined(parts)

    def close(self) -> None:
        for refs in self.pending:
            for ref in refs:
                self.ray.cancel(ref)
        self.pending.clear()
        self._session.close()


__all__ = ["EXTRA", "UNSPLIT", "Batch", "RayRuns", "batch_sizes", "batch_starts", "combine_batches", "joined", "ray_session",
           "require_ray", "run_batch", "splits"]
