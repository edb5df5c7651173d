"""TorchRL as a client: ``GymEnv(id)`` and ``GymWrapper`` of a vector env on every registered id.

TorchRL's ``GymEnv`` builds an env by calling its constructor with ``frameskip=`` and drops the
argument only on Python's own ``TypeError: ... got an unexpected keyword argument``; its
``GymWrapper`` of a vector env reads the env's ``autoreset_mode`` and (TorchRL 0.15, Gymnasium
>= 1.1) accepts only ``SAME_STEP`` or ``DISABLED``: the native vector envs are made with
``autoreset_mode=SAME_STEP`` (their default is NEXT_STEP). ``check_env_specs`` rolls the env out and
checks every tensor against the declared specs; the 250-step rollout then runs past the ship ids'
200-step episodes (``break_when_any_done=False``), so an autoreset is exercised.
"""

import importlib.metadata

import gymnasium as gym
import pytest
from gymnasium.vector import AutoresetMode

torchrl_envs = pytest.importorskip("torchrl.envs")
pytestmark = pytest.mark.slow  # TorchRL imports for seconds
from torchrl.envs.utils import check_env_specs  # noqa: E402

from ship_gym import RECORDED_IDS, records  # noqa: E402
from ship_gym.registration import BUOY_ENV_IDS, FORECAST_ENV_IDS, RECORDED_ENV_IDS, SHIP_ENV_IDS  # noqa: E402

ENV_IDS = sorted([*SHIP_ENV_IDS, *RECORDED_ENV_IDS, *FORECAST_ENV_IDS, *BUOY_ENV_IDS])
ROLLOUT_STEPS = 250
NUM_ENVS = 8


def _recorded_extra(env_id):
    """Skip a recorded id without py3wafo's data files (looked up, not imported: ``import wafo`` takes
    tens of seconds)."""
    if env_id in RECORDED_IDS:
        try:
            importlib.metadata.distribution(records.DISTRIBUTION)
        except importlib.metadata.PackageNotFoundError:
            pytest.skip("the recorded ids need the extra 'records'")


def _check(env, batch, env_id):
    check_env_specs(env, seed=0)
    rollout = env.rollout(ROLLOUT_STEPS, break_when_any_done=False)
    assert rollout.batch_size == (*batch, ROLLOUT_STEPS)
    assert rollout["next", "observation"].isfinite().all()
    assert rollout["next", "reward"].isfinite().all()
    # a ship episode ends at step 200 and restarts (each env once in 250 steps); a buoy episode is 600 steps
    ends = rollout["next", "done"].squeeze(-1).sum(-1)
    assert (ends == (0 if env_id in BUOY_ENV_IDS else 1)).all(), ends


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_gym_env(env_id):
    """``GymEnv(id)``: TorchRL makes the env itself (``frameskip`` probed and dropped)."""
    _recorded_extra(env_id)
    env = torchrl_envs.GymEnv(env_id)
    try:
        _check(env, (), env_id)
    finally:
        env.close()


def _check_vector(vec, env_id):
    env = torchrl_envs.GymWrapper(vec)
    try:
        _check(env, (NUM_ENVS,), env_id)
    finally:
        env.close()


@pytest.mark.parametrize("env_id", ["ShipEstimate-v0", "BuoyPredict-v0"])
def test_gym_wrapper_of_sync_vector_env(env_id):
    """``GymWrapper`` of Gymnasium's own vector env of the id, in the autoreset mode TorchRL takes
    (one ship and one buoy id: the single envs of every id already pass :func:`test_gym_env`)."""
    _recorded_extra(env_id)
    vec = gym.make_vec(env_id, NUM_ENVS, vectorization_mode="sync",
                       vector_kwargs={"autoreset_mode": AutoresetMode.SAME_STEP})
    _check_vector(vec, env_id)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_gym_wrapper_of_native_vector_env(env_id):
    """``GymWrapper(gym.make_vec(id, 8, autoreset_mode=SAME_STEP))``: the native batched env, its
    autoreset mode read from the env; the default NEXT_STEP one is refused by TorchRL."""
    _recorded_extra(env_id)
    vec = gym.make_vec(env_id, NUM_ENVS, vectorization_mode="vector_entry_point",
                       autoreset_mode=AutoresetMode.SAME_STEP)
    assert vec.autoreset_mode == vec.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    _check_vector(vec, env_id)


def test_gym_wrapper_refuses_the_default_next_step_mode():
    """TorchRL's own check reads the attribute: the NEXT_STEP default is refused, not misread."""
    vec = gym.make_vec("ShipEstimate-v0", NUM_ENVS)
    assert vec.autoreset_mode == AutoresetMode.NEXT_STEP
    with pytest.raises(RuntimeError, match="auto-reset mode must be one of SAME_STEP or DISABLED"):
        torchrl_envs.GymWrapper(vec)
