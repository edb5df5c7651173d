"""What a training run is asked, read without torch: the shipped checkpoints, the architectures,
the seed ranges, :class:`TrainConfig` and the ``train`` subcommand's arguments.

``ship-gym --help`` and ``ship-gym train --help`` read this module only; the training itself
(:mod:`agents.training`) imports torch when it runs.

**Seeds.** Evaluation and the leaderboard use env seeds from ``ship_gym.task.EVAL_SEED`` =
10_000_000 upward; training stays below. The training episodes of training seed ``s`` (``0 <= s <
800``) come from the env seed ``TRAIN_SEED_BASE + s * SEED_STRIDE`` (1_000_000 ... 8_990_000), the
validation episodes from ``VALIDATION_SEED`` = 9_000_000.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

from ship_gym import ENV_IDS, FORECAST_IDS, RECORDED_IDS
from ship_gym.errors import UserInputError
from ship_gym.io import check_output_dir
from ship_gym.task import EVAL_SEED

CHECKPOINT_DIR = Path(__file__).resolve().parent / "checkpoints"
"""The shipped checkpoints (read only: training writes to ``./checkpoints`` of the working directory)."""

AGENT_NAMES: tuple[str, ...] = tuple(sorted(p.stem for p in CHECKPOINT_DIR.glob("*.json")))
"""The shipped checkpoints, ``ARCH-ENV_ID`` (e.g. ``gru-ShipEstimate-v0``)."""

ARCHITECTURES = ("paper-rmlp", "paper-tdl", "gru", "kalmannet", "linear-filter")
"""The networks of :mod:`agents.networks`."""
RL_ARCHS = ("ppo", "recurrent-ppo")
"""The SB3 policies of :mod:`agents.rl`."""
FORECAST_ARCHS = ("gru",)
"""The architectures with a probabilistic multi-lead head, the ones that train on the Forecast ids."""

SHIP_IDS = tuple(dict.fromkeys(ENV_IDS + RECORDED_IDS + FORECAST_IDS))
"""The ids the learned estimators train on: the ship ids, simulated and recorded (whose training
seeds draw training windows only), Estimate, Predict and Forecast."""

SIZE_LIMITS = {"hidden": 4096, "layers": 16, "n_time": 1024, "n_waves": 1024, "taps": 256,
               "lstm_hidden_size": 4096, "net_arch": 4096, "n_gains": 1_000_000}
"""Upper bounds of the size arguments a network or a checkpoint may ask for (a list: of each entry, at most 16)."""

TRAIN_LIMITS = {
    "train_episodes": (1, 1_000_000), "val_episodes": (1, 100_000), "batch_size": (1, 65_536), "bptt": (1, 100_000),
    "max_iters": (1, 10**9), "eval_every": (1, 10**9), "patience": (1, 10**6), "hidden": (1, SIZE_LIMITS["hidden"]),
    "layers": (1, SIZE_LIMITS["layers"]), "n_time": (0, SIZE_LIMITS["n_time"]), "n_waves": (1, SIZE_LIMITS["n_waves"]),
    "paper_pairs": (1, 1_000_000), "paper_max_passes": (1, 10**9), "threads": (1, 1024),
}
"""The integer arguments of :class:`TrainConfig` and their ranges."""

DEFAULT_SAVE_DIR = "checkpoints"
"""Where ``ship-gym train`` writes by default: ``./checkpoints/ARCH-ENV_ID.{pt,json}``."""

TRAIN_SEED_BASE = 1_000_000
SEED_STRIDE = 10_000
MAX_TRAIN_SEED = 800
VALIDATION_SEED = 9_000_000


def _arg(default, help: str):
    """A :class:`TrainConfig` field with its ``--help`` text (``metadata["help"]``)."""
    return field(default=default, metadata={"help": help})


@dataclass
class TrainConfig:
    """Every argument of a training run (CleanRL style); the CLI mirrors these fields, each field's
    ``metadata["help"]`` is its ``--help`` text."""

    arch: str = "gru"
    env_id: str = "ShipEstimate-v0"
    seed: int = _arg(0, "training seed in [0, 800): weights, batch order and the block of training env seeds")
    train_episodes: int = _arg(4096, "episodes in the training pool (gru, kalmannet, linear-filter)")
    val_episodes: int = _arg(256, "validation episodes (env seed 9 000 000) for early stopping and the bar")
    batch_size: int = _arg(128, "episodes per batch")
    bptt: int = _arg(50, "truncated BPTT length in steps")
    lr: float = _arg(3e-3, "Adam learning rate (gru, kalmannet, linear-filter)")
    max_iters: int = _arg(100_000, "maximum batches")
    max_seconds: float = _arg(600.0, "wall-time budget of the training loop")
    eval_every: int = _arg(20, "batches between validations")
    patience: int = _arg(12, "validations without improvement before stopping (lr halves every patience/3)")
    grad_clip: float = _arg(1.0, "gradient-norm clip")
    hidden: int = _arg(64, "GRU units (gru, kalmannet)")
    layers: int = _arg(1, "GRU layers (gru)")
    n_time: int = _arg(24, "learned time-feature frequencies (gru)")
    n_waves: int = _arg(8, "learned oscillators of the predict step (kalmannet, linear-filter)")
    gain_bound: float = _arg(2.0, "soft bound of the normalised gain (kalmannet, linear-filter)")
    feature_clip: float = _arg(5.0, "soft clip of the normalised features, 0 = off (kalmannet)")
    output_adapt: float = _arg(0.0, "bound of the GRU's correction to the prediction row, 0 = off "
                                    "(kalmannet, Predict ids)")
    # the seed's back-propagation (paper-rmlp / paper-tdl)
    paper_pairs: int = _arg(150, "training pairs of the seed's networks")
    paper_lr: float | None = _arg(None, "learning rate of the seed's networks (default 0.005 rmlp / 0.001 tdl)")
    paper_momentum: float | None = _arg(None, "momentum of the seed's networks (default 0.2 rmlp / 0.1 tdl)")
    paper_tolerance: float = _arg(0.01, "stop when the training error falls below this")
    paper_max_passes: int = _arg(5000, "stop after this many passes")
    teacher: str | None = _arg(None, "a baseline whose outputs on the training episodes are the targets "
                                     "(distillation), e.g. bayes")
    """None: the true states (Estimate) or the future measurements (Predict)"""
    threads: int = _arg(1, "torch threads")
    progress: bool = True
    save: str | None = None
    """checkpoint path stem to write (None: do not save)"""
    env_kwargs: dict = field(default_factory=dict)

    def validate(self) -> None:
        if self.arch not in ARCHITECTURES:
            raise UserInputError(f"unknown architecture {self.arch!r}; choose from {', '.join(ARCHITECTURES)}")
        if not (0 <= self.seed < MAX_TRAIN_SEED):
            raise UserInputError(f"training seed must lie in [0, {MAX_TRAIN_SEED}) (evaluation seeds start at "
                                 f"{EVAL_SEED}), got {self.seed}")
        for name, (low, high) in TRAIN_LIMITS.items():
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or not low <= value <= high:
                raise UserInputError(f"{name} must be an integer in [{low:,}, {high:,}], got {value!r}")
        for name in ("feature_clip", "output_adapt", "paper_lr", "paper_momentum"):  # the paper's None: the seed's
            v = getattr(self, name)
            if (v is not None or not name.startswith("paper_")) and not (v >= 0 and math.isfinite(v)):
                raise UserInputError(f"{name} must be >= 0, got {v}")
        if self.output_adapt and self.arch != "kalmannet":
            raise UserInputError(f"output_adapt is a kalmannet option, not {self.arch}'s")
        for name in ("lr", "max_seconds", "grad_clip", "paper_tolerance", "gain_bound"):
            if not (getattr(self, name) > 0 and math.isfinite(getattr(self, name))):
                raise UserInputError(f"{name} must be a positive finite number, got {getattr(self, name)}")
        if self.teacher is not None:
            from baselines import BASELINE_NAMES  # at training time only: --help stays light

            if self.teacher not in BASELINE_NAMES:
                raise UserInputError(f"teacher must be a baseline ({', '.join(BASELINE_NAMES)}), got {self.teacher!r}")
            if self.arch.startswith("paper-"):
                raise UserInputError(f"{self.arch} follows the seed's procedure and takes no teacher")


_NO_FLAG = ("arch", "env_id", "env_kwargs", "progress", "save")
"""The :class:`TrainConfig` fields without a ``--flag`` of their own (positional, or spelled otherwise)."""


def field_type(f: dataclasses.Field) -> type:
    """The value type of a :class:`TrainConfig` field: its default's, or for an optional field
    (default None) the type its annotation names first (``str | None``: str, ``float | None``: float)."""
    if f.default is not None:
        return type(f.default)
    return str if str(f.type).startswith("str") else float


def default_save_stem(arch: str, env_id: str) -> str:
    """``checkpoints/ARCH-ENV_ID`` in the current directory."""
    return str(Path(DEFAULT_SAVE_DIR) / f"{arch}-{env_id}")


def checkpoint_stem(path) -> Path:
    """The stem of a checkpoint named ``NAME``, ``NAME.pt`` or ``NAME.json`` (only those two
    suffixes are stripped: ``run.best`` is the stem of ``run.best.pt``)."""
    return Path(re.sub(r"\.(pt|json)\Z", "", str(path)))


def checkpoint_files(path) -> tuple[Path, Path]:
    """``(STEM.pt, STEM.json)`` of a checkpoint path."""
    stem = checkpoint_stem(path)
    if not stem.name or stem.name == "..":  # '', '.pt', 'dir/..': no file name to put a suffix on
        raise UserInputError(f"{str(path)!r} names no checkpoint: it has no file name")
    return stem.with_name(stem.name + ".pt"), stem.with_name(stem.name + ".json")


def _package_dirs() -> list[Path]:
    """The directories of the installed packages (found, not imported)."""
    import importlib.util

    dirs = []
    for name in ("agents", "baselines", "ship_gym"):
        spec = importlib.util.find_spec(name)
        if spec is not None and spec.submodule_search_locations:
            dirs += [Path(p).resolve() for p in spec.submodule_search_locations]
    return dirs


def check_save_stem(stem, force: bool = False) -> Path:
    """The checkpoint stem ``stem`` (``NAME``, ``NAME.pt`` or ``NAME.json``) if it may be written.

    ValueError, naming the file, before any training: an existing ``.pt``/``.json`` without
    ``force``, a stem inside an installed package (the shipped checkpoints are read only), or a
    directory that cannot be written (:func:`ship_gym.io.check_output_dir`)."""
    base = checkpoint_stem(stem)
    if not base.name or base.name in (".", ".."):
        raise UserInputError(f"--save {stem!r} names no file")
    if str(stem).endswith(("/", os.sep)) or base.is_dir():  # adir/ would write adir.pt beside the directory
        raise UserInputError(f"--save {stem} names a directory: name a checkpoint stem in it, e.g. {base / 'ARCH-ENV_ID'}")
    for path in (base, *checkpoint_files(base)):
        if path.exists() and not path.is_file():  # /dev/null: the files would go beside it, into /dev
            what = "a directory" if path.is_dir() else "not a regular file (a device, pipe or socket)"
            raise UserInputError(f"--save {stem}: {path} is {what}")
    target = base.resolve()
    for package in _package_dirs():
        if target == package or package in target.parents:
            raise UserInputError(f"--save {stem}: refusing to write into the installed package ({package}); "
                                 f"use a path outside it, e.g. the default ./{default_save_stem('ARCH', 'ENV_ID')}")
    for path in checkpoint_files(base):
        if path.exists() and not force:
            raise UserInputError(f"{path} exists; pass --force to overwrite it or --save another stem")
    check_output_dir(base.parent, "--save")
    return base


def add_train_parser(subparsers) -> argparse.ArgumentParser:
    """Add the ``train`` subcommand (every :class:`TrainConfig` field as ``--flag``); the caller sets ``func``."""
    p = subparsers.add_parser(
        "train", help="train a learned estimator against an environment",
        description="Train a learned estimator (agents.training.TrainConfig). The checkpoint goes to "
                    f"./{DEFAULT_SAVE_DIR}/ARCH-ENV_ID.pt and .json in the current directory unless --save says "
                    "otherwise; an existing file is never overwritten without --force. Rank it with "
                    "ship-gym leaderboard --entrant checkpoints/ARCH-ENV_ID (the same stem).")
    p.add_argument("arch", choices=ARCHITECTURES)
    p.add_argument("env_id")
    for f in dataclasses.fields(TrainConfig):
        if f.name in _NO_FLAG:
            continue
        kind, text = field_type(f), f.metadata["help"]
        if "(default" not in text:  # a help that states its default says it once
            text += " (default %(default)s)" if f.default is not None else " (default: none)"
        p.add_argument("--" + f.name.replace("_", "-"), dest=f.name, type=kind, default=f.default,
                       metavar="BASELINE" if f.name == "teacher" else kind.__name__.upper(), help=text)
    p.add_argument("--save", default=None, metavar="STEM",
                   help=f"checkpoint stem: writes STEM.pt and STEM.json (default ./{DEFAULT_SAVE_DIR}/ARCH-ENV_ID; "
                        "'none' to skip); --entrant STEM ranks it")
    p.add_argument("--force", action="store_true", help="overwrite an existing checkpoint at the stem")
    p.add_argument("--no-progress", dest="progress", action="store_false")
    return p


def train_command(cfg: TrainConfig) -> str | None:
    """The command that repeats run ``cfg``: ``python -m agents.training train ARCH ENV_ID`` with
    every argument that differs from its default (``--save``, or ``--save none``); None for a run
    with ``env_kwargs`` (they have no flag)."""
    import shlex

    if cfg.env_kwargs:
        return None
    words = ["python", "-m", "agents.training", "train", cfg.arch, cfg.env_id]
    for f in dataclasses.fields(TrainConfig):
        value = getattr(cfg, f.name)
        if f.name in _NO_FLAG or value == f.default:
            continue
        words += ["--" + f.name.replace("_", "-"), str(value)]
    words += ["--save", cfg.save if cfg.save is not None else "none"]
    return " ".join(shlex.quote(w) for w in words)


def config_from_args(args) -> TrainConfig:
    """The :class:`TrainConfig` of parsed ``train`` arguments, its save stem checked (see :func:`check_save_stem`)."""
    values = {f.name: getattr(args, f.name) for f in dataclasses.fields(TrainConfig) if hasattr(args, f.name)}
    save = values.get("save")
    save = default_save_stem(args.arch, args.env_id) if save is None else save
    force = bool(getattr(args, "force", False))
    values["save"] = None if save.lower() == "none" else str(check_save_stem(save, force=force))
    cfg = TrainConfig(**values)
    cfg.validate()
    return cfg


__all__ = [
    "AGENT_NAMES", "ARCHITECTURES", "CHECKPOINT_DIR", "DEFAULT_SAVE_DIR", "FORECAST_ARCHS", "MAX_TRAIN_SEED", "RL_ARCHS",
    "SEED_STRIDE", "SHIP_IDS", "SIZE_LIMITS", "TRAIN_SEED_BASE", "TrainConfig", "VALIDATION_SEED", "add_train_parser",
    "check_save_stem", "checkpoint_files", "checkpoint_stem", "config_from_args", "default_save_stem", "field_type",
    "train_command",
]
