"""Learned estimators for ship_gym: the seed's networks, a GRU, a KalmanNet-style hybrid, SB3 PPO.

    import agents
    est = agents.load_agent("gru-ShipEstimate-v0")      # a shipped checkpoint, no training
    action, state = est.predict(obs, state, episode_start)
    est = agents.train(arch="gru", env_id="ShipEstimate-v0", seed=0, max_seconds=60)

:data:`AGENT_NAMES` lists the shipped checkpoints (``agents/checkpoints/NAME.pt`` + ``NAME.json``,
named ``ARCH-ENV_ID``); every agent is an SB3 ``PolicyPredictor`` with an ``env_id`` attribute.
"""

from __future__ import annotations

import importlib
from pathlib import Path

from agents.config import AGENT_NAMES, CHECKPOINT_DIR, RL_ARCHS, checkpoint_files
from ship_gym.errors import UserInputError


def load_agent(name: str, env_id: str | None = None):
    """The estimator of a shipped checkpoint (a name of :data:`AGENT_NAMES`) or of a checkpoint path.

    ``env_id``, when given, must be the id the checkpoint was trained for (ValueError otherwise).
    """
    path = CHECKPOINT_DIR / name if name in AGENT_NAMES else Path(name)
    if name not in AGENT_NAMES and not checkpoint_files(path)[1].is_file():
        raise UserInputError(f"unknown agent {name!r}: not a shipped agent ({', '.join(AGENT_NAMES) or 'none'}) "
                             "nor a checkpoint path")
    from agents.checkpoints import load_checkpoint, read_config
    from agents.estimator import LearnedEstimator

    meta = read_config(path)
    if meta["arch"] in RL_ARCHS:
        from agents.rl import load_rl_agent

        return load_rl_agent(path, env_id=env_id)
    net, meta = load_checkpoint(path, env_id=env_id)
    return LearnedEstimator(net, meta["env_id"], name=meta.get("name", path.stem), config=meta)


_LAZY = {"train": "agents.training", "TrainConfig": "agents.config", "LearnedEstimator": "agents.estimator"}
"""Names imported on first use: torch is imported only by what needs it (and `python -m agents.training`
runs cleanly)."""


def __getattr__(name: str):
    if name not in _LAZY:
        raise AttributeError(f"module 'agents' has no attribute {name!r}")
    return getattr(importlib.import_module(_LAZY[name]), name)


__all__ = ["AGENT_NAMES", "CHECKPOINT_DIR", "load_agent", "train", "TrainConfig", "LearnedEstimator"]
