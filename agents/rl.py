"""The RL route: SB3 PPO and sb3-contrib RecurrentPPO trained on the environment reward alone.

The agent never sees a true state: it observes ``z(k)`` and is paid ``-(a_q(k) - q(k))^2``
(Estimate ids) or ``-(a(k-h) - q(k))^2`` (Predict ids), exactly as any entrant. PPO's
``MlpPolicy`` is memoryless (its best is a shrinkage of the current measurement, about the
``measurement`` baseline); RecurrentPPO's ``MlpLstmPolicy`` carries an LSTM state and can in
principle filter. The deterministic action is the mean of the Gaussian policy.

The trained policy is saved like every agent (``state_dict`` ``.pt`` + JSON config, arch
``ppo`` / ``recurrent-ppo``) and served by the SB3 policy's own ``predict`` (the
``PolicyPredictor`` protocol; RecurrentPPO's ``(h, c)`` state reset where ``episode_start``).

Training steps the id's native vector env through :class:`ship_gym.wrappers.SB3VecEnv` (one
vectorised step for all sub-environments, SB3's done / ``terminal_observation`` convention);
``--vec dummy`` uses SB3's ``DummyVecEnv`` of single envs instead, for comparison.
``--max-seconds`` bounds the wall clock, ``--eval-every`` records the learning curve (validation
position MSE against env steps and seconds) in the checkpoint's ``history``::

    python -m agents.rl ppo ShipEstimate-v0 --timesteps 200000
    python -m agents.rl recurrent-ppo ShipEstimate-v0 --n-envs 64 --n-steps 64 --batch-size 1024 \\
        --learning-rate 1e-3 --lr-decay --timesteps 50000000 --max-seconds 2580 --eval-every 200000
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np
import torch

from agents.checkpoints import load_checkpoint, save_checkpoint
from agents.config import RL_ARCHS, SEED_STRIDE, TRAIN_SEED_BASE, VALIDATION_SEED, check_save_stem, default_save_stem
from ship_gym.errors import UserInputError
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
    if meta["arch"] == "ppo":
        from stable_baselines3.common.policies import ActorCriticPolicy as Policy
    else:
        from sb3_contrib.common.recurrent.policies import RecurrentActorCriticPolicy as Policy
    # An inference-only policy: SB3 builds an optimizer in the constructor, and a torch optimizer's
    # first use imports torch._dynamo (about 1.4 s); the loaded weights never need one.
    return Policy(task.observation_space, task.action_space, lambda _: 0.0, **meta["net_kwargs"],
                  optimizer_class=_NoOptimizer)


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
             save: str | None = None, threads: int = 1, max_seconds: float | None = None,
             eval_every: int | None = None, val_episodes: int = 256, n_steps: int | None = None,
             batch_size: int | None = None, learning_rate: float = 3e-4, lr_decay: bool = False,
             log_std_init: float = 0.0,
             vec: str = "native", command: str | None = None, log=None) -> RLEstimator:
    """Train PPO / RecurrentPPO for ``timesteps`` env steps (or ``max_seconds``) on the reward alone.

    The ``n_envs`` training sub-environments (``vec``: module docstring) are reset once with the env
    seed ``TRAIN_SEED_BASE + seed * SEED_STRIDE`` (below the validation and evaluation seeds) and
    continued through their autoresets.

    Learning curve: every ``eval_every`` env steps (at the start of a rollout, i.e. after the last
    update) and at the end, the deterministic policy is scored as the arena plays it on
    ``val_episodes`` validation episodes from ``VALIDATION_SEED``; ``(env_steps, wall_seconds,
    val_position_mse_db)`` goes to the checkpoint's ``history``, and the policy of the best
    validation MSE is the one returned and saved (``metrics["best_env_steps"]``).

    ``lr_decay`` (with ``max_seconds``): the learning rate falls linearly in wall time,
    ``lr(t) = learning_rate * (1 - 0.9 min(1, t / max_seconds))``: a run stopped by its budget
    ends at a tenth of it, as a step-count schedule would had the step count been known."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback

    from agents.training import position_mse
    from ship_gym.data import play_episodes
    from ship_gym.play import db
    from ship_gym.wrappers import SB3VecEnv

    if arch not in RL_ARCHS:
        raise UserInputError(f"unknown RL architecture {arch!r}; choose from {', '.join(RL_ARCHS)}")
    if vec not in ("native", "dummy"):
        raise UserInputError(f"vec must be 'native' (SB3VecEnv) or 'dummy' (DummyVecEnv), got {vec!r}")
    counts = {"timesteps": timesteps, "n_envs": n_envs, "val_episodes": val_episodes, "eval_every": eval_every}
    for label, value in counts.items():
        if (value is not None or label != "eval_every") and (type(value) is not int or value < 1):
            raise UserInputError(f"{label} must be a positive integer, got {value!r}")
    if max_seconds is not None and not max_seconds > 0:
        raise UserInputError(f"max_seconds must be positive, got {max_seconds!r}")
    if lr_decay and max_seconds is None:
        raise UserInputError("lr_decay decays over the wall-clock budget: give max_seconds too")
    log = log or (lambda msg: None)
    torch.set_num_threads(threads)
    env_seed = TRAIN_SEED_BASE + seed * SEED_STRIDE
    if vec == "native":
        venv = SB3VecEnv(env_id, n_envs)
    else:
        from stable_baselines3.common.env_util import make_vec_env

        venv = make_vec_env(env_id, n_envs=n_envs)
    # The ship ignores the actions: on Estimate ids the return of an action is its own reward
    # (gamma = 0 is exact); on Predict ids it is paid h steps later (gamma = 0.9 carries it back).
    gamma = 0.0 if venv.get_attr("horizon_steps")[0] == 0 else 0.9
    if arch == "ppo":
        net_kwargs = {"net_arch": [64, 64]}
        n_steps, batch_size = n_steps or 256, batch_size or 512
        algo = PPO
    else:
        from sb3_contrib import RecurrentPPO

        net_kwargs = {"lstm_hidden_size": 64, "net_arch": [64]}
        n_steps, batch_size = n_steps or 200, batch_size or 400
        algo = RecurrentPPO
    if log_std_init != 0.0:
        net_kwargs["log_std_init"] = float(log_std_init)
    t0 = time.perf_counter()

    def wall_clock_lr(_progress_remaining: float) -> float:  # SB3's progress is in steps; the budget is seconds
        return learning_rate * (1.0 - 0.9 * min(1.0, (time.perf_counter() - t0) / max_seconds))

    model = algo("MlpPolicy" if arch == "ppo" else "MlpLstmPolicy", venv, seed=seed, n_steps=n_steps,
                 batch_size=batch_size, learning_rate=wall_clock_lr if lr_decay else learning_rate, gamma=gamma, policy_kwargs=net_kwargs,
                 verbose=0, device="cpu")
    venv.seed(env_seed)  # after the model: BaseAlgorithm(seed=seed) seeded the env with `seed`
    name = f"{arch}-{env_id}"
    config = {"arch": arch, "env_id": env_id, "out_dim": int(venv.action_space.shape[0]), "net_kwargs": net_kwargs,
              "seed": seed}

    history: list[tuple[int, float, float]] = []
    best = {"mse_db": float("inf"), "state": None, "steps": 0}

    def validate(steps: int) -> None:
        est = RLEstimator(model.policy, env_id, name, config)
        # the validation episodes as the arena plays them (one vector env reset with the seed)
        ep, actions = play_episodes(env_id, val_episodes, VALIDATION_SEED, num_envs=val_episodes, make_estimator=lambda _: est)
        model.policy.set_training_mode(False)
        mse_db = round(db(position_mse(task_of(env_id), ep, actions[..., 0])), 4)
        history.append((int(steps), round(time.perf_counter() - t0, 1), mse_db))
        if mse_db < best["mse_db"]:
            best.update(mse_db=mse_db, steps=int(steps),
                        state={k: v.detach().clone() for k, v in model.policy.state_dict().items()})
        log(f"{name}: {steps:>10,d} env steps {history[-1][1]:8.1f} s  validation position MSE {mse_db:8.3f} dB"
            f"  (best {best['mse_db']:.3f} dB at {best['steps']:,d})")

    class Curve(BaseCallback):
        """The wall-clock budget (stop at the first step past it) and the learning-curve record."""

        def __init__(self):
            super().__init__()
            self.next_eval, self.stop_reason = 0, "timesteps"

        def _on_rollout_start(self) -> None:
            if eval_every and self.num_timesteps >= self.next_eval:
                validate(self.num_timesteps)
                self.next_eval = self.num_timesteps + eval_every

        def _on_step(self) -> bool:
            if max_seconds is not None and time.perf_counter() - t0 > max_seconds:
                self.stop_reason = "max_seconds"
                return False
            return True

    curve = Curve()
    model.learn(total_timesteps=timesteps, callback=curve, progress_bar=False)
    seconds = time.perf_counter() - t0
    steps = int(model.num_timesteps)
    metrics = {"timesteps": steps, "train_seconds": round(seconds, 1), "gamma": gamma,
               "steps_per_second": round(steps / seconds, 1), "stop_reason": curve.stop_reason, "n_envs": n_envs,
               "n_steps": n_steps, "batch_size": batch_size, "learning_rate": learning_rate, "lr_decay": lr_decay, "vec": vec}
    config.update({"metrics": metrics, "torch": torch.__version__})
    if eval_every:
        validate(steps)
        model.policy.load_state_dict(best["state"])
        metrics.update(best_env_steps=best["steps"], best_val_position_mse_db=best["mse_db"])
        config.update(history=history, seeds={"train_env_seed": env_seed,
                                              "validation_env_seeds": [VALIDATION_SEED, val_episodes]})
    if command:
        config["command"] = command
    venv.close()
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
    p.add_argument("--n-steps", type=int, default=None, help="rollout length per sub-environment")
    p.add_argument("--batch-size", type=int, default=None, help="minibatch size in env steps")
    p.add_argument("--learning-rate", type=float, default=3e-4)
    p.add_argument("--lr-decay", action="store_true",
                   help="decay the learning rate linearly to a tenth over --max-seconds")
    p.add_argument("--log-std-init", type=float, default=0.0, help="initial log std of the Gaussian policy")
    p.add_argument("--max-seconds", type=float, default=None, help="wall-clock budget of the training")
    p.add_argument("--eval-every", type=int, default=None, metavar="STEPS",
                   help="env steps between learning-curve validations (off by default)")
    p.add_argument("--val-episodes", type=int, default=256)
    p.add_argument("--vec", choices=("native", "dummy"), default="native",
                   help="native: SB3VecEnv over the native vector env; dummy: DummyVecEnv of single envs")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--save", default=None, metavar="STEM",
                   help="checkpoint stem: STEM.pt and STEM.json (default ./checkpoints/ARCH-ENV_ID)")
    p.add_argument("--force", action="store_true", help="overwrite an existing checkpoint at the stem")
    args = p.parse_args(argv)
    # The recorded command reproduces the run; where it was written to is not part of it.
    words, kept = list(sys.argv[1:] if argv is None else argv), []
    while words:
        word = words.pop(0)
        if word == "--save":
            words = words[1:]
        elif word != "--force" and not word.startswith("--save="):
            kept.append(word)
    command = "python -m agents.rl " + " ".join(kept)
    try:
        save = str(check_save_stem(args.save or default_save_stem(args.arch, args.env_id), force=args.force))
        options = {k: v for k, v in vars(args).items() if k not in ("save", "force")}  # train_rl's own names
        est = train_rl(**options, save=save, command=command, log=lambda msg: print(msg, flush=True))
    except UserInputError as exc:  # a bug stays a traceback
        print(f"agents.rl: error: {exc}", file=sys.stderr)
        return 2
    print(f"{est.name}: {est.config['metrics']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
