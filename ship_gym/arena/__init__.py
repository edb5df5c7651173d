"""The arena: entrants, rollout and scoring, the leaderboard and its figures.

It sits above the library (``ship_gym``: model, seas, envs), the baselines and the agents, and
nothing below imports it. Entrants are sealed: built from the id's
:class:`~ship_gym.task.TaskSpec`, never from an env, they see observations and ``episode_start``
only (a privileged baseline also each new episode's sea, through one channel); user entrants run
in a worker process that holds no env and no truth.

* :mod:`ship_gym.arena.entrants` -- the entrant registry (names -> factories, the oracle);
* :mod:`ship_gym.arena.sealed` -- the worker process of a user entrant;
* :mod:`ship_gym.arena.evaluation` -- :func:`evaluate`, the one evaluation function;
* :mod:`ship_gym.arena.runs` -- the leaderboard's runs in this process, in worker processes or on Ray;
* :mod:`ship_gym.arena.leaderboard` -- every entrant on every id, ranked, written row by row;
* :mod:`ship_gym.arena.figures` -- the seed's Figs. 1-8 and the leaderboard chart;
* :mod:`ship_gym.arena.ray_backend` -- the runs as Ray tasks (the optional Ray extra);
* :mod:`ship_gym.arena.sweep` -- hyperparameter sweeps of the learned estimators on Ray Tune.
"""

from ship_gym.arena.entrants import ORACLE, Entrant, default_entrants, resolve_entrant
from ship_gym.arena.evaluation import EvaluationResult, evaluate

__all__ = ["ORACLE", "Entrant", "EvaluationResult", "default_entrants", "evaluate", "resolve_entrant"]
