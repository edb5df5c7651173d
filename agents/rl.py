"""The RL route: SB3 PPO and sb3-contrib RecurrentPPO trained on the environment reward alone.

The agent never sees a true state: it observes ``z(k)`` and is paid ``-(a_q(k) - q(k))^2``
(Estimate ids) or ``-(a(k-h) - q(k))^2`` (Predict ids), exactly as any entrant. PPO's
``MlpPolicy`` is memoryless (its best is a shrinkage of the current measurement, about the
``measurement`` baseline); RecurrentPPO's ``MlpLstmPolicy`` carries an LSTM state and can in
principle filter. The deterministic action is the mean of the Gaussian policy.

The trained policy is saved like every agent (``state_dict`` ``.pt`` + JSON config, arch
``ppo`` / ``recurrent-ppo``) and served by the SB3 policy's own ``predict`` (the
``PolicyPredictor`` protocol; RecurrentPPO's ``(h, c)`` state reset where ``episode_start``).

    python -m agents.rl ppo ShipEstimate-v0 --timesteps 200000
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np
import torch

from agents.checkpoints import load_checkpoint, save_checkpoint
from agents.config import (
    RL_ARCHS,
    SEED_STRIDE,
    TRAIN_SEED_BASE,
    check_save_stem,
    default_save_stem,
)
from ship_gym.task import batch_observations, task_of


class RLEstimator:
    """An SB3 policy behind ``predict`` (deterministic by default), with ``env_id`` and ``name``."""

    privileged = False

    def __init__(self, policy, env_id: str, name: str, config: dict):
        self.policy, self.env_id, self.name, self.config = policy.eval(), env_id, name, config

    def __repr__(self) -> str:
        return f"RLEstimator({self.name!r}, env_id={self.env_id!r})"

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        obs, single = batch_observations(observation, (1,), np.float32)
        if self.config["arch"] == "recurrent-ppo" and episode_start is None:
            episode_start = np.zeros(obs.shape[0], dtype=bool)
        action, state = self.policy.predict(obs[0] if single else obs, state, episode_start, deterministic=True)
        return np.asarray(action, dtype=np.float32), state


def _build_policy(meta: dict):
    task = task_of(meta["env_id"])  # a validated ship id (agents.checkpoints.read_config)
    obs_space, act_space = task.observation_space, task.action_space
    kwargs = dict(meta["net_kwargs"])
    if meta["arch"] == "ppo":
        from stable_baselines3.common.policies import ActorCriticPolicy as Policy
    else:
        from sb3_contrib.common.recurrent.policies import (
            RecurrentActorCriticPolicy as Policy,
        )
    # An inference-only policy: SB3 builds an optimizer in the constructor, and a torch optimizer's
    # first use imports torch._dynamo (about 1.4 s); the loaded weights never need one.
    kwargs["optimizer_class"] = _NoOptimizer
    return Policy(obs_space, act_space, lambda _: 0.0, **kwargs)


class _NoOptimizer:
    """Stands in for the optimizer of a policy that is only evaluated (never stepped)."""

    def __init__(self, params, lr=None, **kwargs):
        self.param_groups = []

    def zero_grad(self, set_to_none: bool = True) -> None:
        pass

    def step(self, closure=None):
        raise RuntimeError("a loaded ship-gym agent is for evaluation: train a new one with agents.rl.train_rl")

    def state_dict(self) -> dict:
        return {}


def load_rl_agent(path, env_id: str | None = None) -> RLEstimator:
    policy, meta = load_checkpoint(path, env_id=env_id, builder=_build_policy)
    return RLEstimator(policy, meta["env_id"], meta.get("name", str(path)), meta)


def train_rl(arch: str, env_id: str, seed: int = 0, timesteps: int = 200_000, n_envs: int = 16,
             save: str | None = None, threads: int = 1) -> RLEstimator:
    """Train PPO / RecurrentPPO for ``timesteps`` env steps on the reward alone.

    Training episodes use the env seeds ``TRAIN_SEED_BASE + seed * SEED_STRIDE + [0, n_envs)``
    (below the evaluation seeds)."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env

    import ship_gym  # noqa: F401

    if arch not in RL_ARCHS:
        raise ValueError(f"unknown RL architecture {arch!r}; choose from {', '.join(RL_ARCHS)}")
    torch.set_num_threads(threads)
    venv = make_vec_env(env_id, n_envs=n_envs, seed=TRAIN_SEED_BASE + seed * SEED_STRIDE)
    # The ship ignores the actions: on Estimate ids the return of an action is its own reward
    # (gamma = 0 is exact); on Predict ids it is paid h steps later (gamma = 0.9 carries it back).
    gamma = 0.0 if venv.get_attr("horizon_steps")[0] == 0 else 0.9
    if arch == "ppo":
        net_kwargs = {"net_arch": [64, 64]}
        model = PPO("MlpPolicy", venv, seed=seed, n_steps=256, batch_size=512, learning_rate=3e-4,
                    gamma=gamma, policy_kwargs=net_kwargs, verbose=0, device="cpu")
    else:
        from sb3_contrib import RecurrentPPO

        net_kwargs = {"lstm_hidden_size": 64, "net_arch": [64]}
        model = RecurrentPPO("MlpLstmPolicy", venv, seed=seed, n_steps=200, batch_size=400, learning_rate=3e-4,
                             gamma=gamma, policy_kwargs=net_kwargs, verbose=0, device="cpu")
    t0 = time.perf_counter()
    model.learn(total_timesteps=timesteps, progress_bar=False)
    seconds = time.perf_counter() - t0
    name = f"{arch}-{env_id}"
    config = {"arch": arch, "env_id": env_id, "out_dim": int(venv.action_space.shape[0]), "net_kwargs": net_kwargs,
              "seed": seed, "metrics": {"timesteps": timesteps, "train_seconds": round(seconds, 1), "gamma": gamma},
              "torch": torch.__version__}
    if save:
        save_checkpoint(save, model.policy, config)
    return RLEstimator(model.policy, env_id, name, config)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m agents.rl", description="Train PPO / RecurrentPPO on the reward alone.")
    p.add_argument("arch", choices=RL_ARCHS)
    p.add_argument("env_id")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--timesteps", type=int, default=200_000)
    p.add_argument("--n-envs", type=int, default=16)
    p.add_argument("--save", default=None, metavar="STEM",
                   help="checkpoint stem: STEM.pt and STEM.json (default ./checkpoints/ARCH-ENV_ID)")
    p.add_argument("--force", action="store_true", help="overwrite an existing checkpoint at the stem")
    args = p.parse_args(argv)
    try:
        save = str(check_save_stem(args.save or default_save_stem(args.arch, args.env_id), force=args.force))
        est = train_rl(args.arch, args.env_id, args.seed, args.timesteps, args.n_envs, save)
    except ValueError as exc:
        print(f"agents.rl: error: {exc}", file=sys.stderr)
        return 2
    print(f"{est.name}: {est.config['metrics']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
