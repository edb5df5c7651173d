"""The entrant registry: one place that maps names to estimator factories.

An entrant is a factory ``make(task: TaskSpec) -> estimator`` (an SB3 ``PolicyPredictor``) with
the ids it supports. The CLI, the leaderboard, the figures and the benchmarks all resolve names
here (:func:`resolve_entrant`):

* a baseline of ``baselines.BASELINE_NAMES`` (ship ids) or ``baselines.buoy.BUOY_BASELINE_NAMES``
  (buoy ids), built in this process from the task;
* a shipped agent of ``agents.AGENT_NAMES``, on the id it was trained for (an agent of an
  irregular-sea id also on the recorded id of its task, ``SIM_TO_REAL``);
* a user entrant, ``[LABEL=]module:attribute`` (an estimator object, or a factory ``make(task)``)
  or ``[LABEL=]path/to/checkpoint.pt``: sealed, it runs in a worker process that holds no env and
  no truth (:mod:`ship_gym.arena.sealed`), under the operating-system sandbox of
  :mod:`ship_gym.arena.sandbox` unless ``sandboxed=False``; its row is labelled LABEL, or the spec
  itself. A label may not be the name of a built-in entrant (every gap is measured against the
  built-in oracle's row, found by its name).

The ids of a user entrant: a checkpoint's own (read from its validated JSON, no code runs); an
object or factory's ``env_ids`` (or ``env_id``) attribute; otherwise every id whose action shape
its estimator answers (probed on one zero observation).
"""

from __future__ import annotations

import importlib.machinery
import importlib.util
import os
import sys
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

import ship_gym
from ship_gym.arena.sandbox import Sandbox
from ship_gym.arena.sealed import (
    DEFAULT_MEMORY, DEFAULT_TIMEOUT, EntrantFailure, SealedWorker, build_estimator, checkpoint_stem,
)
from ship_gym.errors import UserInputError
from ship_gym.registration import SIM_TO_REAL
from ship_gym.task import TaskSpec

ORACLE = "kalman-matched"
"""The Bayes-optimal filter of the ship ids (clairvoyant on random and irregular seas): every gap
is measured against it, on the same episodes."""

BAYES = "bayes"
"""The Bayes bound without privilege (a Rao-Blackwellized particle filter over the unknown sea):
on the random and irregular ids every gap is also measured against it, on the same episodes."""

KINDS = ("baseline", "agent", "user")

FAMILIES = ("naive", "kalman", "adaptive", "learned", "user", "privileged")
"""How the chart and the page group entrants: naive (the measurement, the double integrator), Kalman
filters, adaptive filters, learned estimators, user entrants; a run that reads the true sea is
shown as privileged, whatever its family."""

BASELINE_FAMILIES = {"measurement": "naive", "climatology": "naive", "buoy-highpass": "naive", "lainiotis": "adaptive", "bayes": "adaptive"}
"""Families of the baselines that are not Kalman filters."""


def default_family(kind: str, name: str) -> str:
    """The family of an entrant that declares none: learned (agents), user, or the baseline's."""
    return {"agent": "learned", "user": "user"}.get(kind) or BASELINE_FAMILIES.get(name, "kalman")


def module_origin(module: str, search: list[str]) -> str | None:
    """The file or package directory that ``import module`` would load from ``search`` (then the
    interpreter's own finders), found without running any of its code (only its top-level name
    is looked up); None when it is not found."""
    top = module.split(".")[0]
    try:
        spec = importlib.machinery.PathFinder.find_spec(top, search) or importlib.util.find_spec(top)
    except (ImportError, ValueError):
        return None
    if spec is None:
        return None
    if spec.submodule_search_locations:  # a package (a namespace package: its first directory)
        return os.path.realpath(next(iter(spec.submodule_search_locations)))
    if spec.origin and os.path.isfile(spec.origin):
        return os.path.realpath(spec.origin)
    return None


def entrant_paths(target: str, cwd: str, search: list[str]) -> tuple[str, ...]:
    """What a user entrant's worker must see of its own: a checkpoint's ``.pt`` and ``.json``; a
    module's directory (a module file's directory, or a package's own directory). Empty when the
    target names nothing that exists (the worker's import then fails and says why)."""
    stem = checkpoint_stem(target)
    if stem is not None:
        stem = os.path.realpath(os.path.join(cwd, stem))
        return tuple(p for p in (stem + ".pt", stem + ".json") if os.path.exists(p))
    module = target.partition(":")[0]
    origin = module_origin(module, [cwd] + [p for p in search if p not in ("", cwd)])
    if origin is None:
        return ()
    return (origin,) if os.path.isdir(origin) else (os.path.dirname(origin),)


@dataclass
class Entrant:
    """A named estimator factory and the ids it runs on (``env_ids`` None: every id, or probed).

    In-process entrants have ``make``; a user entrant has ``spec`` and runs sealed in a worker
    (``timeout`` seconds per run, ``memory`` bytes of address space), sandboxed unless
    ``sandboxed`` is False; ``hidden`` are paths its sandbox must not show (the output directory,
    the other user entrants' files)."""

    name: str
    kind: str
    make: Callable[[TaskSpec], object] | None = None
    env_ids: tuple[str, ...] | None = None
    spec: str | None = None
    timeout: float = DEFAULT_TIMEOUT
    memory: int | None = DEFAULT_MEMORY
    family: str = ""
    """one of FAMILIES (default: from the kind, and for a baseline from BASELINE_FAMILIES)"""
    sandboxed: bool = True
    hidden: tuple[str, ...] = ()
    _worker: SealedWorker | None = field(default=None, init=False, repr=False, compare=False)
    _declared: dict | None = field(default=None, init=False, repr=False, compare=False)

    def __post_init__(self):
        if self.kind not in KINDS:
            raise UserInputError(f"entrant kind must be one of {KINDS}, got {self.kind!r}")
        if (self.make is None) == (self.spec is None):
            raise UserInputError(f"entrant {self.name!r} needs exactly one of make (in process) and spec (sealed)")
        if not self.family:
            self.family = default_family(self.kind, self.name)
        if self.family not in FAMILIES:
            raise UserInputError(f"entrant family must be one of {FAMILIES}, got {self.family!r}")

    @property
    def sealed(self) -> bool:
        return self.spec is not None

    def own_paths(self) -> tuple[str, ...]:
        """The files and directories a sealed entrant's sandbox shows of its own (:func:`entrant_paths`)."""
        return entrant_paths(self.spec, os.getcwd(), sys.path) if self.sealed else ()

    @property
    def worker(self) -> SealedWorker:
        if self._worker is None:
            sandbox = Sandbox(own=self.own_paths(), hidden=self.hidden) if self.sandboxed else None
            self._worker = SealedWorker(self.spec, timeout=self.timeout, memory=self.memory, sandbox=sandbox)
        return self._worker

    def declared(self) -> dict:
        """What a sealed entrant declares when it loads (name, env_ids), from its first worker."""
        if self._declared is None:
            self._declared = self.worker.start()
        return self._declared

    def build(self, task: TaskSpec):
        """The estimator for ``task``: built here from the task, or a sealed worker's proxy."""
        if self.sealed:
            return self.worker.build(task, self.name)
        return build_estimator(self.make, task)

    def skip_reason(self, task: TaskSpec) -> str | None:
        """Why this entrant does not run on ``task`` (None: it runs)."""
        ids = self.env_ids
        if ids is None and self.sealed:
            try:
                declared = self.declared().get("env_ids")
            except EntrantFailure:
                return None  # it runs, and its row records the failure
            if declared is None:
                return self._probe(task)
            ids = tuple(declared)
        if ids is not None and task.env_id not in ids:
            return f"it runs on {', '.join(ids)}" if ids else "it declares env_ids empty, no id"
        return None

    def _probe(self, task: TaskSpec) -> str | None:
        """Build on ``task`` and answer one zero observation: a wrong action shape skips the id.
        A probe that fails is no skip (the run will record the failure as the entrant's error)."""
        try:
            est = self.build(task)
            obs = np.zeros((1,) + task.observation_shape, dtype=np.float32)
            action, _ = est.predict(obs, None, np.ones(1, dtype=bool))
        except Exception:  # noqa: BLE001  (EntrantFailure included)
            return None
        if np.shape(action) != (1,) + task.action_shape:
            return f"it answers actions of shape {np.shape(action)[1:]}, the id needs {task.action_shape}"
        return None

    def __getstate__(self):
        """Pickled for another process without its worker: the process that runs it starts its own."""
        return {**self.__dict__, "_worker": None}

    def close(self) -> None:
        """Stop a sealed entrant's worker and everything it started (the next run starts a fresh one)."""
        if self._worker is not None:
            self._worker.close()

    def hide(self, paths) -> None:
        """Hide ``paths`` too from this entrant's sandbox: a worker built before is dropped, so that
        the next one is started with them hidden (what it declared is kept)."""
        hidden = tuple(dict.fromkeys(self.hidden + tuple(paths)))
        if hidden != self.hidden:
            self.close()
            self._worker = None
            self.hidden = hidden


class _MakeBaseline:
    """``make(task)`` of a baseline entrant (a named class, not a closure: worker processes
    receive entrants pickled)."""

    def __init__(self, name: str, buoy: bool = False):
        self.name, self.buoy = name, buoy

    def __call__(self, task: TaskSpec):
        if self.buoy:
            from baselines.buoy import make_buoy_baseline

            return make_buoy_baseline(self.name, task)
        import baselines

        return baselines.make_baseline(self.name, task)


def _baseline(name: str) -> Entrant:
    import baselines
    from baselines.buoy import BUOY_BASELINE_NAMES

    if name in BUOY_BASELINE_NAMES:
        return Entrant(name, "baseline", _MakeBaseline(name, buoy=True), ship_gym.BUOY_ENV_IDS)
    ids = ship_gym.FORECAST_IDS if name in baselines.FORECAST_BASELINE_NAMES else tuple(
        dict.fromkeys(ship_gym.ENV_IDS + ship_gym.RECORDED_IDS + ship_gym.FORECAST_IDS))
    return Entrant(name, "baseline", _MakeBaseline(name), ids)


class _LoadAgent:
    """``make(task)`` of a shipped agent: its checkpoint, loaded once per process when it first runs
    (a pickled copy, as a worker process receives it, loads its own)."""

    def __init__(self, name: str, env_id: str, ids: tuple[str, ...]):
        self.name, self.env_id, self.ids, self._agent = name, env_id, ids, None

    def __getstate__(self):
        return {**self.__dict__, "_agent": None}

    def __call__(self, task: TaskSpec):
        if task.env_id not in self.ids:
            raise UserInputError(f"{self.name} was trained for {self.env_id}, not {task.env_id}")
        if self._agent is None:
            import agents

            self._agent = agents.load_agent(self.name, env_id=self.env_id)
        return self._agent


_ANNOUNCED: set[str] = set()
"""The shipped agents whose leaving out (a missing extra) this process has said already."""


def _missing_records() -> str | None:
    """Why the recorded ids cannot run here (py3wafo's records are not installed), else None."""
    from ship_gym.records import MissingRecordsError, check_available

    try:
        check_available()
    except MissingRecordsError as exc:
        return str(exc)
    return None


def _announce_left_out(name: str, env_id: str) -> None:
    """Say once, in one line on stderr, that the shipped agents of the recorded ids are left out
    when the extra ``records`` is missing (they are still listed: they run on no id here)."""
    if env_id not in ship_gym.RECORDED_IDS or name in _ANNOUNCED:
        return
    reason = _missing_records()
    if reason is None:
        return
    import agents
    from agents.checkpoints import read_config

    group = [n for n in agents.AGENT_NAMES if read_config(agents.CHECKPOINT_DIR / n)["env_id"] in ship_gym.RECORDED_IDS]
    group = group if name in group else [name]
    _ANNOUNCED.update(group)
    print(f"ship-gym: the agents of the recorded ids are left out ({', '.join(group)}): {reason}", file=sys.stderr)


def _agent(name: str) -> Entrant:
    """A shipped checkpoint on the id it was trained for (and an irregular-sea agent on the
    recorded id of its task), read from the checkpoint's validated JSON: no env is made, so a base
    install without the extra ``records`` lists every agent (:func:`_announce_left_out`)."""
    import agents
    from agents.checkpoints import read_config

    env_id = read_config(agents.CHECKPOINT_DIR / name)["env_id"]
    _announce_left_out(name, env_id)
    # an agent of a simulated sea also meets the measured sea of its task: the sim-to-real rows
    ids = (env_id,) + ((SIM_TO_REAL[env_id],) if env_id in SIM_TO_REAL else ())
    return Entrant(name, "agent", _LoadAgent(name, env_id, ids), ids)


def _builtins() -> dict:
    """Every built-in entrant's name (the baselines, ship then buoy, and the shipped agents) and the
    function that makes it."""
    import agents
    import baselines
    from baselines.buoy import BUOY_BASELINE_NAMES

    return {**dict.fromkeys(baselines.BASELINE_NAMES + BUOY_BASELINE_NAMES, _baseline),
            **dict.fromkeys(agents.AGENT_NAMES, _agent)}


def default_entrants() -> list[Entrant]:
    """Every baseline on the ids of its family and every shipped agent on the id it was trained for."""
    return [make(name) for name, make in _builtins().items()]


def check_unique_names(entrants: list[Entrant]) -> None:
    """ValueError when two entrants share a name (a row, and a gap's reference, is found by its name)."""
    seen = set()
    for entrant in entrants:
        if entrant.name in seen:
            raise UserInputError(f"two entrants are named {entrant.name!r}: give each --entrant its own LABEL=")
        seen.add(entrant.name)


def split_label(spec: str) -> tuple[str, str]:
    """``(label, target)`` of ``LABEL=target`` (the label defaults to the target itself)."""
    label, sep, target = spec.partition("=")
    if sep and label and target and ":" not in label and os.sep not in label:
        return label, target
    return spec, spec


def resolve_entrant(spec: str, timeout: float = DEFAULT_TIMEOUT, memory: int | None = DEFAULT_MEMORY,
                    sandboxed: bool = True) -> Entrant:
    """The entrant named by ``spec`` (module docstring); ValueError naming the problem otherwise.

    A user checkpoint's JSON is validated here (no code runs); a user module is imported only in
    its worker, when it first runs (``sandboxed``: under the sandbox)."""
    import agents
    import baselines
    from baselines.buoy import BUOY_BASELINE_NAMES

    make = _builtins().get(spec)
    if make is not None:
        return make(spec)
    label, target = split_label(spec)
    if label != spec and label in _builtins():
        raise UserInputError(f"the label {label!r} of {spec!r} is a built-in entrant's name: choose another LABEL")
    stem = checkpoint_stem(target)
    if stem is not None:
        from agents.checkpoints import read_config

        if not os.path.isfile(stem + ".json"):
            raise UserInputError(f"no checkpoint at {target} (needs {stem}.json beside {stem}.pt)")
        meta = read_config(stem)  # validated data: the id is known before any code of the checkpoint's runs
        # an absolute path: the worker starts where the sandbox shows its files, not in this directory
        return Entrant(label, "user", env_ids=(meta["env_id"],), spec=os.path.abspath(stem) + ".pt", timeout=timeout,
                       memory=memory, sandboxed=sandboxed)
    if ":" not in target:
        raise UserInputError(
            f"unknown entrant {spec!r}: not a baseline ({', '.join(baselines.BASELINE_NAMES + BUOY_BASELINE_NAMES)}), "
            f"not a shipped agent ({', '.join(agents.AGENT_NAMES)}), not module:attribute, not a checkpoint path"
        )
    return Entrant(label, "user", spec=target, timeout=timeout, memory=memory, sandboxed=sandboxed)


__all__ = ["BAYES", "FAMILIES", "ORACLE", "Entrant", "check_unique_names", "default_family", "default_entrants",
           "resolve_entrant", "split_label"]
