"""Hyperparameter sweeps of the learned estimators on Ray Tune: ``ship-gym sweep CONFIG.toml``.

A TOML file declares a search over the arguments of ``ship-gym train`` (the fields of
:class:`agents.config.TrainConfig`: arch, env id, seed, hidden size, lr, max_seconds, ...):

* ``[train]`` -- arguments every trial shares;
* ``[grid]`` -- lists: every combination is a trial (Tune's grid search);
* ``[random]`` -- distributions, drawn afresh for every trial: ``{choice = [...]}``,
  ``{uniform = [lo, hi]}``, ``{loguniform = [lo, hi]}``, ``{randint = [lo, hi]}`` (both ends included);
* ``[sweep]`` -- ``samples`` (the grid is run that many times, each with new random draws),
  ``scheduler`` (``"fifo"``, or ``"asha"`` with ``[asha]``), ``seed`` of the random draws,
  ``cpus_per_trial``, ``max_concurrent``, ``max_failures``, ``name`` and ``storage`` of the Tune
  experiment;
* ``[evaluation]`` -- ``episodes`` and ``seed`` of the held-out scoring.

:func:`load_config` validates it all before anything runs: an unknown key, a wrong type or a value
out of range is one ``ValueError`` naming the file and the field.

Each trial is a Tune function trainable (:func:`trial`) that calls :func:`agents.training.train`,
the training of ``ship-gym train``: after every validation round it reports the validation
position MSE (dB) -- what ASHA compares at its rungs -- and, when the round is a new best, that
best's weights as a Tune checkpoint in the project's format (``ARCH-ENV_ID.pt`` + ``.json``, the
weights read with ``torch.load(weights_only=True)``); the finished run reports the final one. The
paper networks have no validation rounds: they report once, at the end.

At the end every trial's checkpoint is scored on the held-out evaluation episodes by the arena's
:func:`~ship_gym.arena.evaluation.evaluate` (seed :data:`~ship_gym.task.EVAL_SEED`: the
leaderboard's episodes; the intervals of :mod:`ship_gym.arena.intervals`), and ``OUT/sweep.csv`` and
``OUT/sweep.md`` list every trial. The best trial of each (arch, env id) -- by its validation MSE:
choosing by the evaluation episodes would fit the leaderboard's own episodes -- is copied to
``OUT/best/ARCH-ENV_ID.pt`` and ``.json``, ready for ``ship-gym leaderboard --entrant
LABEL=OUT/best/ARCH-ENV_ID``.

The Tune experiment lives in ``OUT/trials`` (or ``storage/name``); an interrupted sweep is continued
with ``--resume`` (``Tuner.restore``): finished trials are kept, unfinished ones start again.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import gc
import io
import logging
import math
import os
import re
import tempfile
import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from agents.config import TrainConfig, field_type
from ship_gym.arena.leaderboard import FULL_EPISODES, cell, markdown_cell
from ship_gym.arena.ray_backend import ray_session, require_ray
from ship_gym.errors import UserInputError
from ship_gym.io import atomic_write, check_output_dir
from ship_gym.task import EVAL_SEED, task_of

try:  # the progress callback is a Tune callback; without Ray this module still validates configs
    from ray.tune import Callback as _TuneCallback
except ImportError:
    _TuneCallback = object

METRIC = "val_mse_db"
"""What a trial reports each validation round (position MSE on the validation episodes, dB) and ASHA compares."""

TRIALS_DIR = "trials"
CONFIG_COPY = "sweep.toml"
BEST_DIR = "best"
MAX_TRIALS = 100_000
MAX_EVAL_SEED = 2**63 - 1
NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,99}")

NOT_SWEPT = {"save": "each trial's checkpoint goes through Tune", "progress": "a trial shows no bar",
             "env_kwargs": "a sweep trains on the ids as registered"}
"""TrainConfig fields a sweep sets itself, and why."""

SECTIONS = ("sweep", "asha", "evaluation", "train", "grid", "random")
DISTRIBUTIONS = ("choice", "uniform", "loguniform", "randint")


def _number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _integer(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _train_kinds() -> dict[str, type]:
    """The sweepable TrainConfig fields and their value type: int, float or str."""
    return {f.name: field_type(f) for f in dataclasses.fields(TrainConfig) if f.name not in NOT_SWEPT}


# per value type of a TrainConfig field: the check of a TOML value and what it must be; what suits it instead of
# a distribution that draws another type
_VALUE_CHECKS = {int: (_integer, "an integer"), float: (_number, "a number"),
                 str: (lambda v: isinstance(v, str), "a string")}
_USE = {int: "an integer: use randint", float: "a number: use uniform or loguniform", str: "a string: use choice"}
_DRAWS = {"randint": (int, "integers"), "uniform": (float, "real numbers"), "loguniform": (float, "real numbers")}
"""Per distribution with bounds: the value type it draws."""


def _setting(default, check, what: str, low=None, high=None, section: str = "sweep", key: str = ""):
    """The field of the TOML's setting ``[section] key`` (default: the field's name): ``check`` says whether a
    value is ``what`` it must be, and it must lie in ``[low, high]`` (None: unbounded)."""
    return field(default=default, metadata={"section": section, "key": key, "check": (check, what, low, high)})


@dataclass
class SweepConfig:
    """A validated sweep (the module docstring's TOML)."""

    path: str
    text: str
    name: str = _setting(TRIALS_DIR, lambda v: isinstance(v, str) and bool(NAME.fullmatch(v)),
                         "a name of letters, digits, '_', '.' and '-'")
    samples: int = _setting(1, _integer, "an integer", 1, MAX_TRIALS)
    scheduler: str = _setting("fifo", lambda v: v in ("fifo", "asha"), "\"fifo\" or \"asha\"")
    seed: int = _setting(0, _integer, "an integer", 0, 2**32 - 1)
    cpus_per_trial: float = _setting(1.0, _number, "a number", 0.01, 1024)
    max_concurrent: int = _setting(0, _integer, "an integer (0: as many as fit)", 0, MAX_TRIALS)
    max_failures: int = _setting(0, _integer, "an integer", 0, 100)
    storage: str | None = _setting(None, lambda v: isinstance(v, str) and bool(v.strip()), "a directory or URI")
    grace_rounds: int = _setting(2, _integer, "an integer", 1, 10**6, "asha")
    reduction_factor: float = _setting(3.0, _number, "a number", 1.01, 100, "asha")
    max_rounds: int = _setting(100, _integer, "an integer", 1, 10**9, "asha")
    eval_episodes: int = _setting(FULL_EPISODES, _integer, "an integer", 2, 1_000_000, "evaluation", "episodes")
    eval_seed: int = _setting(EVAL_SEED, _integer, "an evaluation seed (training seeds stay below them)", EVAL_SEED,
                              MAX_EVAL_SEED, "evaluation", "seed")
    fixed: dict = field(default_factory=dict)
    grid: dict = field(default_factory=dict)
    random: dict = field(default_factory=dict)
    """key -> (distribution, values)"""

    @property
    def n_trials(self) -> int:
        return math.prod(len(v) for v in self.grid.values()) * self.samples

    def param_space(self) -> dict:
        """Tune's search space: the fixed arguments, the grid and the distributions."""
        from ray import tune

        space = dict(self.fixed)
        space.update({k: tune.grid_search(list(v)) for k, v in self.grid.items()})
        for key, (dist, values) in self.random.items():  # randint's upper end is exclusive in Tune, included here
            space[key] = (tune.choice(list(values)) if dist == "choice" else tune.randint(values[0], values[1] + 1)
                          if dist == "randint" else getattr(tune, dist)(*values))
        return space


def _fail(path, where: str, problem: str):
    raise UserInputError(f"{path}: {where}: {problem}")


def _unknown(path, where: str, key: str, known) -> None:
    hint = f" (did you mean {key.replace('-', '_')}?)" if key.replace("-", "_") in known else ""
    _fail(path, f"{where}{key}", f"unknown key{hint}; known: {', '.join(known)}")


def _check_train_value(path, where: str, key: str, value, kind: type):
    """``value`` for TrainConfig field ``key`` (ints accepted for floats), checked by TrainConfig's own rules."""
    from agents.training import SHIP_IDS

    check, what = _VALUE_CHECKS[kind]
    if not check(value):
        _fail(path, where, f"{key} must be {what}, got {value!r}")
    value = float(value) if kind is float else value
    if key == "env_id" and value not in SHIP_IDS:
        _fail(path, where, f"env_id {value!r} is not an id the agents train on ({', '.join(SHIP_IDS)})")
    try:
        dataclasses.replace(TrainConfig(), **{key: value}).validate()
    except UserInputError as exc:
        _fail(path, where, str(exc))
    return value


def _check_distribution(path, key: str, spec, kind: type):
    where = f"random.{key}"
    if not isinstance(spec, dict) or len(spec) != 1 or next(iter(spec)) not in DISTRIBUTIONS:
        _fail(path, where, f"must be one of {', '.join('{' + d + ' = [...]}' for d in DISTRIBUTIONS)}, got {spec!r}")
    dist, values = next(iter(spec.items()))
    where = f"{where}.{dist}"
    if not isinstance(values, list) or not values:
        _fail(path, where, f"must be a non-empty list, got {values!r}")
    if dist == "choice":
        return dist, [_check_train_value(path, f"{where}[{i}]", key, v, kind) for i, v in enumerate(values)]
    if len(values) != 2:
        _fail(path, where, f"must be [low, high], got {values!r}")
    if kind is not _DRAWS[dist][0]:
        _fail(path, where, f"{dist} draws {_DRAWS[dist][1]}; {key} is {_USE[kind]}")
    lo, hi = (_check_train_value(path, f"{where}[{i}]", key, v, kind) for i, v in enumerate(values))
    if not lo < hi:
        _fail(path, where, f"needs low < high, got [{lo}, {hi}]")
    if dist == "loguniform" and lo <= 0:
        _fail(path, where, f"needs low > 0, got {lo}")
    return dist, [lo, hi]


def _arch_env_pairs(path, cfg: SweepConfig) -> None:
    """The seed's networks run on one kind of id only: paper-rmlp estimates, paper-tdl predicts."""
    def candidates(key, default):
        if key in cfg.grid:
            return cfg.grid[key], f"grid.{key}"
        if key in cfg.random:
            return cfg.random[key][1], f"random.{key}"
        return [cfg.fixed.get(key, default)], f"train.{key}" if key in cfg.fixed else f"the default {key}"

    defaults = TrainConfig()
    archs, arch_where = candidates("arch", defaults.arch)
    ids, id_where = candidates("env_id", defaults.env_id)
    for arch in archs:
        for env_id in ids:
            predicts = task_of(env_id).horizon_steps > 0
            if (arch == "paper-rmlp" and predicts) or (arch == "paper-tdl" and not predicts):
                kind = "an Estimate" if arch == "paper-rmlp" else "a Predict"
                _fail(path, f"{arch_where} x {id_where}", f"{arch} trains on {kind} id only, not on {env_id}")


def load_config(path: str) -> SweepConfig:
    """The validated sweep of the TOML file ``path`` (ValueError naming the file and field)."""
    try:
        raw = Path(path).read_bytes()
    except OSError as exc:
        raise UserInputError(f"cannot read sweep config {path}: {exc.strerror}") from None
    try:
        text = raw.decode()
        body = tomllib.loads(text)
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise UserInputError(f"{path}: not valid TOML ({exc})") from None
    cfg = SweepConfig(path=path, text=text)
    for section in body:
        if section not in SECTIONS:
            _unknown(path, "", section, SECTIONS)
        if not isinstance(body[section], dict):
            _fail(path, section, f"must be a table ([{section}]), got {body[section]!r}")
    settings = {}  # section -> key -> field of the scalar settings
    for f in dataclasses.fields(SweepConfig):
        if f.metadata:
            settings.setdefault(f.metadata["section"], {})[f.metadata["key"] or f.name] = f
    for section, fields in settings.items():
        for key, value in body.get(section, {}).items():
            if key not in fields:
                _unknown(path, f"{section}.", key, list(fields))
            check, what, low, high = fields[key].metadata["check"]
            if not check(value) or (low is not None and not low <= value <= high):
                bounds = f" in [{low:,}, {high:,}]" if low is not None else ""
                _fail(path, f"{section}.{key}", f"must be {what}{bounds}, got {value!r}")
            setattr(cfg, fields[key].name, float(value) if fields[key].type == "float" else value)
    if "asha" in body and cfg.scheduler != "asha":
        _fail(path, "asha", 'is read only with scheduler = "asha" in [sweep]')
    if cfg.max_rounds < cfg.grace_rounds:
        _fail(path, "asha.max_rounds", f"must be >= grace_rounds ({cfg.grace_rounds}), got {cfg.max_rounds}")
    kinds = _train_kinds()
    seen = {}
    for section in ("train", "grid", "random"):
        for key, value in body.get(section, {}).items():
            if key in NOT_SWEPT:
                _fail(path, f"{section}.{key}", f"is set by the sweep ({NOT_SWEPT[key]})")
            if key not in kinds:
                _unknown(path, f"{section}.", key, list(kinds))
            if key in seen:
                _fail(path, f"{section}.{key}", f"is also set in [{seen[key]}]")
            seen[key] = section
            if section == "train":
                cfg.fixed[key] = _check_train_value(path, f"train.{key}", key, value, kinds[key])
            elif section == "grid":
                if not isinstance(value, list) or not value:
                    _fail(path, f"grid.{key}", f"must be a non-empty list, got {value!r}")
                cfg.grid[key] = [_check_train_value(path, f"grid.{key}[{i}]", key, v, kinds[key])
                                 for i, v in enumerate(value)]
            else:
                cfg.random[key] = _check_distribution(path, key, value, kinds[key])
    for key in ("arch", "env_id"):  # an empty file would train the defaults for 600 s, unasked
        if not any(key in body.get(section, {}) for section in ("train", "grid", "random")):
            _fail(path, "train", f"names no {key}: set {key} in [train], [grid] or [random] (what is trained on "
                                 "what is the search's to say, not a default's)")
    _arch_env_pairs(path, cfg)
    if cfg.n_trials > MAX_TRIALS:
        _fail(path, "grid", f"makes {cfg.n_trials:,} trials (at most {MAX_TRIALS:,})")
    return cfg


# -- one trial -----------------------------------------------------------------------------------

def trial(config: dict) -> None:
    """One trial, a Tune function trainable (module docstring): ``ship-gym train`` with ``config``'s
    arguments (:func:`agents.config.config_from_args`)."""
    from ray import tune

    from agents.config import config_from_args
    from agents.training import train

    logging.getLogger("ray.train").setLevel(logging.WARNING)  # not a line per checkpoint in the driver's console
    kinds = _train_kinds()
    values = {k: kinds[k](v) for k, v in config.items()}  # Tune's draws may be numpy scalars
    args = argparse.Namespace(**{**dataclasses.asdict(TrainConfig()), **values})
    name = f"{args.arch}-{args.env_id}"
    with tempfile.TemporaryDirectory(prefix="ship-gym-trial-") as tmp:
        final = os.path.join(tmp, "final")
        os.makedirs(final)
        args.save, args.force, args.progress = os.path.join(final, name), False, False
        cfg = config_from_args(args)

        def on_validation(record, save):
            metrics = {METRIC: record["val_position_mse_db"], "best_val_mse_db": record["best_val_position_mse_db"],
                       "iterations": record["iteration"], "train_seconds": record["seconds"]}
            if record["best_iteration"] != record["iteration"]:
                tune.report(metrics)
                return
            with tempfile.TemporaryDirectory(dir=tmp) as best:  # Tune copies it into the trial's storage
                save(os.path.join(best, name))
                tune.report(metrics, checkpoint=tune.Checkpoint.from_directory(best))

        estimator = train(cfg, log=lambda *_: None, on_validation=on_validation)
        m = estimator.config["metrics"]
        metrics = {METRIC: m["val_position_mse_db"], "best_val_mse_db": m["val_position_mse_db"],
                   "iterations": m.get("iterations", m.get("passes")), "train_seconds": m.get("train_seconds"),
                   "kalman_matched_val_db": m["kalman_matched_val_db"], "stop_reason": m["stop_reason"], "finished": True}
        tune.report({k: v for k, v in metrics.items() if v is not None}, checkpoint=tune.Checkpoint.from_directory(final))


def trial_dirname(trial) -> str:
    return trial.trial_id


# -- progress ----------------------------------------------------------------------------------

ENDED = ("TERMINATED", "ERROR")
"""Trial statuses of Tune that are final (a trial stopped by ASHA is terminated)."""

_BARS: dict[str, dict] = {}
"""Per experiment path, in the driver: the progress bar of the fit under way and its best value
(Tune pickles its callbacks into the experiment; a bar does not pickle)."""


class _Progress(_TuneCallback):
    """The sweep's bar: the trials that ended of all, the best validation MSE reported so far."""

    def __init__(self, key: str):
        self.key = key

    def on_step_begin(self, iteration, trials, **info):
        run = _BARS.get(self.key)
        if run is not None:
            ended = sum(t.status in ENDED for t in trials)
            if ended != run["bar"].n:
                run["bar"].update(ended - run["bar"].n)

    def on_trial_result(self, iteration, trials, trial, result, **info):
        run = _BARS.get(self.key)
        value = result.get(METRIC)
        if run is not None and isinstance(value, (int, float)) and value < run["best"]:
            run["best"] = value
            run["bar"].set_postfix_str(f"best validation {value:.3f} dB ({trial.trial_id})", refresh=False)


# -- the sweep -----------------------------------------------------------------------------------

@dataclass
class SweepOutcome:
    """What :func:`run_sweep` did: ``rows`` (one per trial) and ``paths`` written, or
    ``interrupted`` with ``done`` of ``trials`` ended (nothing written but the experiment)."""

    config: SweepConfig
    out: str
    trials: int
    done: int
    interrupted: bool
    seconds: float
    rows: list = field(default_factory=list)
    paths: dict = field(default_factory=dict)


def experiment_path(cfg: SweepConfig, out: str) -> str:
    """Where the Tune experiment lives: ``storage/name`` (default ``OUT/trials``)."""
    if cfg.storage and "://" in cfg.storage:
        return f"{cfg.storage.rstrip('/')}/{cfg.name}"
    return os.path.join(os.path.abspath(cfg.storage or out), cfg.name)


def _tuner(cfg: SweepConfig, path: str, resume: bool, callbacks):
    from ray import tune
    from ray.tune.schedulers import ASHAScheduler, FIFOScheduler
    from ray.tune.search import BasicVariantGenerator

    trainable = tune.with_resources(trial, {"cpu": cfg.cpus_per_trial})
    if resume:
        return tune.Tuner.restore(path, trainable, resume_unfinished=True)
    scheduler = (ASHAScheduler(time_attr="training_iteration", max_t=cfg.max_rounds, grace_period=cfg.grace_rounds,
                               reduction_factor=cfg.reduction_factor)
                 if cfg.scheduler == "asha" else FIFOScheduler())
    return tune.Tuner(
        trainable, param_space=cfg.param_space(),
        tune_config=tune.TuneConfig(metric=METRIC, mode="min", scheduler=scheduler, num_samples=cfg.samples,
                                    search_alg=BasicVariantGenerator(random_state=cfg.seed),
                                    max_concurrent_trials=cfg.max_concurrent or None, reuse_actors=True,
                                    trial_dirname_creator=trial_dirname),
        run_config=tune.RunConfig(name=os.path.basename(path), storage_path=os.path.dirname(path) or ".",
                                  checkpoint_config=tune.CheckpointConfig(num_to_keep=1),
                                  failure_config=tune.FailureConfig(max_failures=cfg.max_failures),
                                  verbose=0, callbacks=[_Progress(path), *callbacks]))


def run_sweep(config_path: str, out: str, resume: bool = False, address: str | None = None, progress: bool = True,
              callbacks=(), command: str = "") -> SweepOutcome:
    """Run (or with ``resume`` continue) the sweep of ``config_path`` into ``out`` (module docstring).
    ``callbacks``: more Tune callbacks (they are saved with the experiment)."""
    from tqdm.auto import tqdm

    cfg = load_config(config_path)
    check_output_dir(out, "--out")
    require_ray("ship-gym sweep")
    start = time.perf_counter()
    path = experiment_path(cfg, out)
    copy = os.path.join(out, CONFIG_COPY)
    # Tune writes an experiment snapshot whenever a trial checkpoints, and warns about them by default;
    # its console tables give way to the sweep's bar (the legacy output is silent at verbose=0)
    os.environ.setdefault("TUNE_WARN_EXCESSIVE_EXPERIMENT_CHECKPOINT_SYNC_THRESHOLD_S", "0")
    os.environ.setdefault("RAY_AIR_NEW_OUTPUT", "0")
    from ray import tune

    exists = tune.Tuner.can_restore(path)
    if exists and not resume:
        raise UserInputError(f"--out {out} holds a sweep already ({path}): pass --resume to continue it, "
                             "or choose another --out")
    if resume and not exists:
        raise UserInputError(f"--resume: no sweep to continue at {path}")
    if resume and _saved_config(copy) != tomllib.loads(cfg.text):
        raise UserInputError(f"{config_path} is not the config the sweep at {out} started with ({copy}); "
                             "resume with that one")
    with ray_session(address, "ship-gym sweep") as ray:
        cpus = ray.cluster_resources().get("CPU", 0)
        if cfg.cpus_per_trial > cpus:  # Tune would wait for them for ever
            raise UserInputError(f"{config_path}: sweep.cpus_per_trial: {cfg.cpus_per_trial:g} CPUs per trial is more than "
                                 f"the Ray cluster has ({cpus:g}): no trial could start")
        if not resume:
            atomic_write(copy, cfg.text)
        bar = tqdm(total=cfg.n_trials, desc="sweep", unit="trial", disable=not progress, dynamic_ncols=True)
        _BARS[path] = {"bar": bar, "best": math.inf}
        try:
            grid = _tuner(cfg, path, resume, callbacks).fit()
            # Tune's logger callbacks leave their result files open and buffered after an interrupted
            # fit; collecting them closes the files, so the trial directories hold every result reported
            gc.collect()
            # The saved experiment tells an interrupted fit from a finished one (on Ctrl-C Tune marks
            # the trials of the fit terminated, but saves them as they were)
            done = sum(t.status in ENDED for t in tune.ExperimentAnalysis(path).trials)
            bar.update(done - bar.n)
        finally:
            bar.close()
            _BARS.pop(path, None)
        results = sorted(grid, key=_trial_id)
        outcome = SweepOutcome(cfg, out, cfg.n_trials, done, done < cfg.n_trials, 0.0)  # Tune adds trials as it goes
        if not outcome.interrupted:
            outcome.rows = _score(cfg, results, progress)
            outcome.paths = _write(cfg, outcome.rows, out, command)
    outcome.seconds = time.perf_counter() - start
    return outcome


def _saved_config(copy: str) -> dict:
    try:
        with open(copy, "rb") as f:
            return tomllib.load(f)
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise UserInputError(f"--resume: cannot read the sweep's config {copy} ({exc})") from None


def _trial_id(result) -> str:
    return os.path.basename(str(result.path).rstrip("/"))


# -- scoring and the tables ----------------------------------------------------------------------

def evaluate_checkpoint(name: str, weights: bytes, config: bytes, episodes: int, seed: int) -> dict:
    """The held-out score of one checkpoint (its ``.pt`` and ``.json``): the arena's evaluation on
    ``episodes`` evaluation episodes from ``seed``, the gap to the oracle on the same episodes."""
    from agents import load_agent
    from ship_gym.arena.evaluation import evaluate

    with tempfile.TemporaryDirectory(prefix="ship-gym-score-") as tmp:
        stem = os.path.join(tmp, name)
        atomic_write(stem + ".pt", weights)
        atomic_write(stem + ".json", config)
        agent = load_agent(stem)
    result = evaluate(lambda task: agent, agent.env_id, episodes=episodes, seed=seed, oracle=True)
    return {k: v for k, v in result.summary().items()
            if k in ("position_mse_db", "position_mse_db_ci", "velocity_mse_db", "velocity_mse_db_ci", "gap_db",
                     "gap_db_ci", "mean_reward")}


def _checkpoint_files(result) -> tuple[str, bytes, bytes] | None:
    """``(ARCH-ENV_ID, .pt bytes, .json bytes)`` of a trial's latest checkpoint, None without one."""
    if result.checkpoint is None:
        return None
    with result.checkpoint.as_directory() as d:
        names = sorted(f[:-3] for f in os.listdir(d) if f.endswith(".pt"))
        if len(names) != 1:
            return None
        return names[0], Path(d, names[0] + ".pt").read_bytes(), Path(d, names[0] + ".json").read_bytes()


def _score(cfg: SweepConfig, results, progress: bool) -> list[dict]:
    """One row per trial, its checkpoint scored on the held-out episodes (Ray tasks, one CPU each)."""
    import ray
    from tqdm.auto import tqdm

    task = ray.remote(num_cpus=1)(evaluate_checkpoint)
    rows, files, pending = [], {}, {}  # pending: the scoring task -> its trial's row
    for r in results:
        metrics = r.metrics or {}
        values = {**dataclasses.asdict(TrainConfig()), **(r.config or {})}
        row = {"trial": _trial_id(r), "arch": values["arch"], "env_id": values["env_id"],
               "config": {k: values[k] for k in _train_kinds()},
               "status": "error" if r.error else "finished" if metrics.get("finished") else "stopped early",
               "rounds": metrics.get("training_iteration"), "iterations": metrics.get("iterations"),
               "best_val_mse_db": metrics.get("best_val_mse_db"), "seconds": metrics.get("time_total_s"),
               "error": _one_line(r.error) if r.error else "", "best": False}
        found = _checkpoint_files(r)
        if found is not None:
            files[row["trial"]] = found
            pending[task.remote(*found, cfg.eval_episodes, cfg.eval_seed)] = row
        rows.append(row)
    bar = tqdm(total=len(pending), desc="held-out scores", unit="trial", disable=not progress)
    while pending:
        ready, _ = ray.wait(list(pending), num_returns=1)
        row = pending.pop(ready[0])
        try:
            row.update(ray.get(ready[0]))
        except ray.exceptions.RayError as exc:
            # a checkpoint that does not load or score, or a worker lost, is that trial's error; a bug
            # of the scoring itself (any other exception inside the task) is every trial's: a traceback
            if isinstance(exc, ray.exceptions.RayTaskError) and not isinstance(exc.cause, UserInputError):
                raise
            row["error"] = _one_line(exc)
            files.pop(row["trial"])
        bar.update(1)
    bar.close()
    best = {}
    for row in rows:
        value = row.get("best_val_mse_db")
        if row["trial"] in files and row["status"] != "error" and isinstance(value, (int, float)) and math.isfinite(value):
            key = (row["arch"], row["env_id"])
            if key not in best or value < best[key]["best_val_mse_db"]:
                best[key] = row
    for row in best.values():
        row["best"] = True
        row["checkpoint"] = files[row["trial"]]
    return rows


def _one_line(error) -> str:
    text = str(error).strip().splitlines()
    return " ".join(text[-1:])[:300] if text else type(error).__name__


def columns(cfg: SweepConfig) -> list[tuple[str, str]]:
    """The table's columns (key, header): the trial, what varied, the scores."""
    varied = [(k, k) for k in [*cfg.grid, *cfg.random] if k not in ("arch", "env_id")]
    return ([("trial", "trial"), ("status", "status"), ("arch", "arch"), ("env_id", "id")] + varied
            + [("rounds", "reports"), ("iterations", "iterations"), ("best_val_mse_db", "validation MSE (dB)"),
               ("position_mse_db", "held-out MSE (dB)"), ("gap_db", "gap to oracle (dB)"),
               ("seconds", "seconds"), ("best", "best"), ("error", "error")])


def ordered(rows: list[dict]) -> list[dict]:
    """By id, arch, validation MSE (unscored last), trial."""
    def key(r):
        v = r.get("best_val_mse_db")
        return (r["env_id"], r["arch"], not isinstance(v, (int, float)) or not math.isfinite(v),
                v if isinstance(v, (int, float)) else 0.0, r["trial"])
    return sorted(rows, key=key)


def _text(row: dict, key: str) -> str:
    value = row.get(key, row["config"].get(key))
    if key in ("position_mse_db", "gap_db"):
        return cell(row, key)
    if value is None:
        return ""
    if isinstance(value, bool):
        return "yes" if value else ""
    if isinstance(value, float):
        return format(value, {"best_val_mse_db": ".2f", "seconds": ".1f"}.get(key, ".4g"))
    return str(value)


def to_markdown(cfg: SweepConfig, rows: list[dict]) -> str:
    cols = columns(cfg)
    lines = ["| " + " | ".join(h for _, h in cols) + " |", "|" + "---|" * len(cols)]
    for r in ordered(rows):
        lines.append("| " + " | ".join(markdown_cell(_text(r, k)) for k, _ in cols) + " |")
    return "\n".join(lines) + "\n"


def to_csv(cfg: SweepConfig, rows: list[dict]) -> str:
    buf = io.StringIO()
    train_keys = list(_train_kinds())
    bounds = [f"{k}_ci_{end}" for k in ("position_mse_db", "gap_db") for end in ("lo", "hi")]
    names = (["trial", "status"] + train_keys + ["rounds", "iterations", "best_val_mse_db", "position_mse_db",
                                                "gap_db"] + bounds + ["seconds", "best", "checkpoint", "error"])
    writer = csv.DictWriter(buf, fieldnames=names, extrasaction="ignore")
    writer.writeheader()
    for r in ordered(rows):
        flat = {**r["config"], **{k: v for k, v in r.items() if k not in ("config", "checkpoint")}}
        for k in ("position_mse_db", "gap_db"):
            ci = r.get(f"{k}_ci")
            if ci is not None:
                flat[f"{k}_ci_lo"], flat[f"{k}_ci_hi"] = ci
        flat["checkpoint"] = os.path.join(BEST_DIR, f"{r['arch']}-{r['env_id']}") if r.get("best") else ""
        writer.writerow(flat)
    return buf.getvalue()


def _write(cfg: SweepConfig, rows: list[dict], out: str, command: str) -> dict[str, str]:
    """``sweep.md``, ``sweep.csv`` and the best checkpoints in ``out``; returns their paths."""
    paths = {}
    for row in rows:
        if row.get("best"):
            _, weights, config = row["checkpoint"]
            stem = os.path.join(out, BEST_DIR, f"{row['arch']}-{row['env_id']}")
            atomic_write(stem + ".pt", weights)
            atomic_write(stem + ".json", config)
            paths[f"best {row['arch']}-{row['env_id']}"] = stem + ".pt"
    fixed = ", ".join(f"{k} = {v!r}" for k, v in cfg.fixed.items()) or "none"
    header = (f"# ship-gym sweep\n\n{command or 'ship-gym sweep ' + cfg.path}\n\n"
              f"{cfg.n_trials} trials ({cfg.scheduler}); fixed: {fixed}. Held-out: {cfg.eval_episodes} evaluation "
              f"episodes from seed {cfg.eval_seed}, ± the 95 % interval. The best trial of each (arch, id) by "
              f"validation MSE is in {BEST_DIR}/ARCH-ENV_ID.\n\n")
    paths["md"] = os.path.join(out, "sweep.md")
    paths["csv"] = os.path.join(out, "sweep.csv")
    atomic_write(paths["md"], header + to_markdown(cfg, rows))
    atomic_write(paths["csv"], to_csv(cfg, rows))
    return paths


__all__ = ["METRIC", "SweepConfig", "SweepOutcome", "evaluate_checkpoint", "experiment_path", "load_config",
           "run_sweep", "to_csv", "to_markdown", "trial"]
