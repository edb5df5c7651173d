"""The leaderboard's runs as Ray tasks: ``ship-gym leaderboard --backend ray [--address ADDRESS]``.

Ray is an optional extra (``pip install 'ship-gym[ray]'``); without it this module imports, and
:func:`require_ray` says what to install.

Every (id, entrant) run of the leaderboard's plan is submitted at once as one Ray task (one CPU)
that calls :func:`~ship_gym.arena.evaluation.evaluate` on a worker, and the rows are made from the
results in the plan's order, exactly as the local backend makes them: the same rows, bit for bit,
but for the timing columns. A run of more than :data:`~ship_gym.arena.evaluation.EVAL_BATCH`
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

User entrants keep their sealing: the task runs them, as the local backend does, in the arena's
sealed worker process (:mod:`ship_gym.arena.sealed`), started by the task from the driver's
working directory and ``sys.path``; no env reaches their code. Their time limit applies per task.
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import os
import pickle
import sys
from typing import NamedTuple

import numpy as np

from ship_gym.arena.entrants import Entrant
from ship_gym.arena.evaluation import EVAL_BATCH, EvaluationResult, Score, make_vector_env, rollout, score_gap
from ship_gym.arena.sealed import checkpoint_stem
from ship_gym.threads import one_thread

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
        raise ValueError(f"cannot start or reach Ray at {address}: {_first_line(exc)}") from None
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
        raise ValueError(f"cannot reach Ray at {address}: {exc.strerror or exc}") from None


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
    (the first batch) or takes the autoreset step that starts the batch's episodes; each step's
    rewards are summed per sub-environment as the rollout sums them (the rollout keeps only their
    mean, the run needs the episodes')."""

    def __init__(self, venv, resumed: bool):
        self.venv, self.resumed = venv, resumed
        self.num_envs = venv.num_envs
        self.rewards = np.zeros(venv.num_envs)

    def reset(self, seed=None, options=None):
        if not self.resumed:
            return self.venv.reset(seed=seed)
        zeros = np.zeros((self.num_envs,) + self.venv.task.action_shape, dtype=np.float32)
        obs, _, _, _, info = self.venv.step(zeros)
        return obs, info

    def step(self, actions):
        out = self.venv.step(actions)
        self.rewards += out[1]
        return out

    def close(self):
        self.venv.close()


class Batch(NamedTuple):
    """One batch of a run: its result (over its episodes) and the total reward of each episode."""

    result: EvaluationResult
    rewards: np.ndarray


def run_batch(entrant: Entrant, env_id: str, episodes: int, seed: int, keep_trace: bool, start: bytes | None) -> Batch:
    """Roll ``entrant`` over one batch of ``episodes`` episodes: from ``reset(seed)`` when ``start``
    is None (the first batch), else from the pickled env of :func:`batch_starts`."""
    venv = pickle.loads(start) if start is not None else make_vector_env(env_id, min(episodes, EVAL_BATCH))
    env = _BatchEnv(venv, resumed=start is not None)
    try:
        task = venv.task
        estimator = entrant.build(task)
        with one_thread():
            result = rollout(estimator, env, task, episodes, seed, keep_trace)
        result.entrant = entrant.name
        return Batch(result, env.rewards[:episodes].copy())
    finally:
        env.close()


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

class _Failed(NamedTuple):
    """What a task answers when its run raised: the exception, to be raised again in the driver."""

    exception: BaseException


def _portable(exc: Exception) -> Exception:
    """``exc`` if it survives pickling (to be raised as itself in the driver), else a RuntimeError with its text."""
    try:
        pickle.loads(pickle.dumps(exc))
    except Exception:  # noqa: BLE001  (an exception type that does not pickle)
        return RuntimeError(f"{type(exc).__name__}: {exc}")
    return exc


@contextlib.contextmanager
def _from_driver(where: tuple[str, list[str]] | None):
    """Run in the driver's working directory with its ``sys.path`` first (``where``; None: as it is),
    so that a sealed entrant's worker resolves its spec as it would beside the driver."""
    if where is None:
        yield
        return
    cwd, path = where
    old_cwd, old_path = os.getcwd(), list(sys.path)
    if os.path.isdir(cwd):
        os.chdir(cwd)
    sys.path[:] = list(dict.fromkeys(path + old_path))
    try:
        yield
    finally:
        os.chdir(old_cwd)
        sys.path[:] = old_path


def _run_task(entrant: Entrant, env_id: str, episodes: int, seed: int, keep_trace: bool,
              start: bytes | None, batched: bool, where):
    """A Ray task: one run (or one batch of one run, ``batched``) of ``entrant`` on ``env_id``, in
    a worker process of the arena's, whose numerical libraries run one thread each
    (:mod:`ship_gym.threads`)."""
    from ship_gym.arena.evaluation import evaluate
    from ship_gym.threads import as_ship_gym_process

    as_ship_gym_process()

    try:
        with _from_driver(where if entrant.sealed else None):
            if batched:
                return run_batch(entrant, env_id, episodes, seed, keep_trace, start)
            return evaluate(entrant, env_id, episodes=episodes, seed=seed, oracle=False, keep_trace=keep_trace)
    except Exception as exc:  # noqa: BLE001  (the driver makes it the entrant's error row)
        return _Failed(_portable(exc))
    finally:
        entrant.close()


def _shippable(entrant: Entrant) -> Entrant:
    """``entrant`` as sent to a worker: a sealed one without the driver's worker process (each task
    starts its own), its checkpoint path absolute."""
    if not entrant.sealed:
        return entrant
    spec = entrant.spec
    if checkpoint_stem(spec) is not None:
        spec = os.path.abspath(spec)
    return dataclasses.replace(entrant, spec=spec)


def finish_run(answers: list, reference: EvaluationResult | None) -> EvaluationResult:
    """A run's result from its tasks' answers (one result, or the batches of a split run), as
    :func:`~ship_gym.arena.evaluation.evaluate` gives it: a failure raised, the batches joined, the
    gap scored against ``reference``."""
    for answer in answers:
        if isinstance(answer, _Failed):
            raise answer.exception
    result = combine_batches(answers) if isinstance(answers[0], Batch) else answers[0]
    if reference is not None:
        score_gap(result, reference)
    return result


class RayRuns:
    """The runs of a leaderboard's plan as Ray tasks, all submitted when it is made;
    :meth:`evaluate` (called in the plan's order, as the local loop calls
    :func:`~ship_gym.arena.evaluation.evaluate`) waits for one run's result. :meth:`close`
    cancels what is left and stops a Ray this object started."""

    def __init__(self, jobs, episodes: int, seed: int, keep_trace: bool, address: str | None = None):
        self._session = ray_session(address)
        self.ray = self._session.__enter__()
        self.pending: dict = {}
        try:
            task = self.ray.remote(num_cpus=1)(_run_task)
            where = (os.getcwd(), list(sys.path))
            sizes = batch_sizes(episodes)
            starts = {}  # the current id's batch starts in the object store (every split entrant of the id shares them)
            for env_id, entrant in jobs:
                shipped = _shippable(entrant)
                if len(sizes) > 1 and splits(entrant):
                    if env_id not in starts:
                        starts = {env_id: [None] + [self.ray.put(s) for s in batch_starts(env_id, episodes, seed)]}
                    refs = [task.remote(shipped, env_id, m, seed, keep_trace and r == 0, starts[env_id][r], True, where)
                            for r, m in enumerate(sizes)]
                else:
                    refs = [task.remote(shipped, env_id, episodes, seed, keep_trace, None, False, where)]
                self.pending[(env_id, id(entrant))] = refs
        except BaseException:
            self.close()
            raise

    def evaluate(self, entrant: Entrant, env_id: str, episodes: int, seed: int, oracle: bool = False,
                 keep_trace: bool = False, reference: EvaluationResult | None = None) -> EvaluationResult:
        """The result of the run of ``entrant`` on ``env_id`` (its gap against ``reference``); its
        error raised here, as :func:`~ship_gym.arena.evaluation.evaluate` raises it."""
        return finish_run(self.ray.get(self.pending.pop((env_id, id(entrant)))), reference)

    def close(self) -> None:
        for refs in self.pending.values():
            for ref in refs:
                self.ray.cancel(ref)
        self.pending.clear()
        if self._session is not None:
            session, self._session = self._session, None
            session.__exit__(None, None, None)


__all__ = ["EXTRA", "UNSPLIT", "Batch", "RayRuns", "batch_sizes", "batch_starts", "combine_batches", "finish_run", "ray_session",
           "require_ray", "run_batch", "splits"]
