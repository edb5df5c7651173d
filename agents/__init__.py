"""Learned estimators for ship_gym: the seed's networks, a GRU, a KalmanNet-style hybrid, SB3 PPO.

    import agents
    est = agents.load_agent("gru-ShipEstimate-v0")      # a shipped checkpoint, no training
    action, state = est.predict(obs, state, episode_start)
    est = agents.train(arch="gru", env_id="ShipEstimate-v0", seed=0, max_seconds=60)

:data:`AGENT_NAMES` lists the shipped checkpoints (``agents/checkpoints/NAME.pt`` + ``NAME.json``,
named ``ARCH-ENV_ID``); every agent is an SB3 ``PolicyPredictor`` with an ``env_id`` attribute.
"""

from __future__ import annotations

from pathlib import Path

from agents.checkpoints import CHECKPOINT_DIR, load_checkpoint, read_config
from agents.estimator import LearnedEstimator

AGENT_NAMES: tuple[str, ...] = tuple(sorted(p.stem for p in CHECKPOINT_DIR.glob("*.json")))
"""The shipped checkpoints, ``ARCH-ENV_ID`` (e.g. ``gru-ShipEstimate-v0``)."""


def load_agent(name: str, env_id: str | None = None):
    """The estimator of a shipped checkpoint (a name of :data:`AGENT_NAMES`) or of a checkpoint path.

    ``env_id``, when given, must be the id the checkpoint was trained for (ValueError otherwise).
    """
    path = CHECKPOINT_DIR / name if name in AGENT_NAMES else Path(name)
    if name not in AGENT_NAMES and not path.with_suffix(".json").is_file():
        raise ValueError(f"unknown agent {name!r}: not a shipped agent ({', '.join(AGENT_NAMES) or 'none'}) "
                         "nor a checkpoint path")
    meta = read_config(path)
    if meta["arch"] in ("ppo", "recurrent-ppo"):
        from agents.rl import load_rl_agent

        return load_rl_agent(path, env_id=env_id)
    net, meta = load_checkpoint(path, env_id=env_id)
    return LearnedEstimator(net, meta["env_id"], name=meta.get("name", path.stem), config=meta)


def __getattr__(name: str):
    # agents.train / agents.TrainConfig, imported lazily so that `python -m agents.training` runs cleanly
    if name in ("train", "TrainConfig"):
        from agents import training

        return getattr(training, name)
    raise AttributeError(f"module 'agents' has no attribute {name!r}")


__all__ = ["AGENT_NAMES", "load_agent", "train", "TrainConfig", "LearnedEstimator"]
