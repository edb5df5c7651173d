"""The simulator's chunks drawn ahead on a helper thread: the same numbers, only drawn earlier."""

import multiprocessing
import pickle
import threading
import time

import gymnasium as gym
import numpy as np
import pytest

import ship_gym  # noqa: F401
from ship_gym.arena.evaluation import EVAL_BATCH
from ship_gym.envs import draw_ahead
from ship_gym.envs.draw_ahead import AHEAD_MIN_ENVS, DrawAhead, draws_ahead
from ship_gym.envs.simulator import CHUNK, ShipSimulator
from ship_gym.model import ShipModel

IDS = ["ShipEstimate-v0", "ShipPredictRandomSea-v0", "ShipEstimateIrregular-v0"]


@pytest.fixture
def takes(monkeypatch):
    """Count the refills served by the helper ([served, refused])."""
    count = [0, 0]
    take = DrawAhead.take

    def counted(self, rng, into):
        out = take(self, rng, into)
        count[out is None] += 1
        return out
    monkeypatch.setattr(DrawAhead, "take", counted)
    return count


def _vector_env(env_id, n, ahead):
    venv = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point")
    venv.unwrapped._sim._draws_ahead = ahead
    return venv


def _run(venv, steps, seed=5, masks=()):
    """Observations, rewards and states of ``steps`` steps (masked resets at the steps in ``masks``)."""
    a = np.zeros(venv.action_space.shape, np.float32)
    obs, info = venv.reset(seed=seed)
    out = [(obs.copy(), info["state"].copy())]
    for t in range(steps):
        if t in masks:
            mask = np.arange(venv.num_envs) % 3 == t % 3
            obs, info = venv.reset(options={"reset_mask": mask})
            out.append((obs.copy(), info["state"].copy()))
        obs, r, _, _, info = venv.step(a)
        out.append((obs.copy(), r.copy(), info["state"].copy()))
    return out


def _same(a, b):
    return len(a) == len(b) and all(np.array_equal(x, y) for p, q in zip(a, b) for x, y in zip(p, q))


@pytest.mark.parametrize("env_id", IDS)
def test_the_vector_env_is_the_same_with_the_helper_and_without(env_id, takes):
    """Through chunk ends, autoresets (step 200, mid-chunk) and masked resets: the same bits, and
    the generator ends in the same state; most refills come from the helper."""
    steps, masks = 5 * CHUNK + 90, (70, 71, 300)
    with_helper, without = _vector_env(env_id, 40, True), _vector_env(env_id, 40, False)
    assert _same(_run(with_helper, steps, masks=masks), _run(without, steps, masks=masks))
    assert with_helper.unwrapped.np_random.bit_generator.state == without.unwrapped.np_random.bit_generator.state
    assert takes[0] >= 3, takes


def test_a_generator_replaced_between_refills_is_never_served_the_old_ones(takes):
    """The helper drew from the old generator: the refill draws from the new one itself."""
    venv, ref = _vector_env("ShipEstimate-v0", 40, True), _vector_env("ShipEstimate-v0", 40, False)
    a = np.zeros(venv.action_space.shape, np.float32)
    for env in (venv, ref):
        env.reset(seed=1)
        for _ in range(10):
            env.step(a)
        env.unwrapped.np_random = np.random.default_rng(99)
    for _ in range(3 * CHUNK):
        assert np.array_equal(venv.step(a)[0], ref.step(a)[0])
    assert takes[1] >= 1, takes


def test_a_generator_moved_by_someone_else_is_not_served(takes):
    """Draws from the env's generator outside the simulator (here: by the caller) move it: the
    helper's chunk is refused and the numbers are those the generator gives now."""
    venv, ref = _vector_env("ShipEstimate-v0", 40, True), _vector_env("ShipEstimate-v0", 40, False)
    a = np.zeros(venv.action_space.shape, np.float32)
    for env in (venv, ref):
        env.reset(seed=2)
    for t in range(3 * CHUNK):
        if t == 30:
            for env in (venv, ref):
                env.unwrapped.np_random.random()
        assert np.array_equal(venv.step(a)[0], ref.step(a)[0])
    assert takes[1] >= 1 and takes[0] >= 1, takes


@pytest.mark.parametrize("env_id", IDS)
def test_pickled_with_chunks_drawn_ahead_continues_identically(env_id):
    venv = _vector_env(env_id, 40, True)
    a = np.zeros(venv.action_space.shape, np.float32)
    venv.reset(seed=4)
    for _ in range(CHUNK + 10):
        venv.step(a)
    time.sleep(0.05)  # let the helper finish its chunks
    clone = pickle.loads(pickle.dumps(venv))
    assert clone.unwrapped._sim._ahead is None
    for _ in range(3 * CHUNK):
        assert np.array_equal(venv.step(a)[0], clone.step(a)[0])


def _child_steps(venv, steps, conn):
    a = np.zeros(venv.action_space.shape, np.float32)
    conn.send([venv.step(a)[0] for _ in range(steps)])
    conn.close()


@pytest.mark.skipif("fork" not in multiprocessing.get_all_start_methods(), reason="no fork here")
def test_a_forked_child_with_a_draw_in_flight_continues_identically():
    """The child's copy of the helper is the parent's (its thread did not come along): the child
    makes its own and draws the same numbers."""
    venv = _vector_env("ShipEstimate-v0", 2000, True)
    a = np.zeros(venv.action_space.shape, np.float32)
    venv.reset(seed=6)
    for _ in range(CHUNK):  # a refill: the helper is drawing the next chunks now
        venv.step(a)
    ctx = multiprocessing.get_context("fork")
    parent, child = ctx.Pipe()
    proc = ctx.Process(target=_child_steps, args=(venv, 2 * CHUNK, child))
    proc.start()
    answered = parent.poll(60)  # a child waiting on the parent's thread would never answer
    theirs = parent.recv() if answered else None
    proc.join(timeout=5)
    if proc.is_alive():
        proc.kill()
    assert answered, "the forked child hung"
    ours = [venv.step(a)[0] for _ in range(2 * CHUNK)]
    assert proc.exitcode == 0
    assert all(np.array_equal(x, y) for x, y in zip(ours, theirs))


def test_take_refuses_another_generator_and_leaves_it_untouched():
    rng, other = np.random.default_rng(0), np.random.default_rng(0)
    ahead = DrawAhead(1000)
    ahead.start(rng)
    before = other.bit_generator.state
    assert ahead.take(other, np.empty(1000)) is None
    assert other.bit_generator.state == before


def test_take_hands_over_the_generator_s_own_next_numbers():
    rng, ref = np.random.default_rng(7), np.random.default_rng(7)
    ahead = DrawAhead(5000)
    ahead.start(rng)
    spare = np.empty(5000)
    for _ in range(4):  # more chunks than the helper holds
        got = ahead.take(rng, spare)
        assert got is not None
        np.testing.assert_array_equal(got, ref.standard_normal(5000))
        assert rng.bit_generator.state == ref.bit_generator.state
        spare = got
    ahead.drop()


def test_the_helper_thread_ends_when_its_buffers_are_full_or_dropped():
    ahead = DrawAhead(1000)
    ahead.start(np.random.default_rng(0))
    deadline = time.monotonic() + 10
    while any(t.name == draw_ahead.THREAD_NAME for t in threading.enumerate()) and time.monotonic() < deadline:
        time.sleep(0.01)
    assert not any(t.name == draw_ahead.THREAD_NAME for t in threading.enumerate())
    ahead.drop()


def test_who_draws_ahead(monkeypatch):
    """Large vector envs, where the process may run on two cores; never one env or the arena's batches."""
    assert not draws_ahead(1) and not draws_ahead(AHEAD_MIN_ENVS - 1)
    monkeypatch.setattr(draw_ahead, "usable_cpus", lambda: 2)
    assert draws_ahead(AHEAD_MIN_ENVS)
    assert not draws_ahead(EVAL_BATCH)  # the arena's largest batch: its workers, a process per core, keep one thread
    monkeypatch.setattr(draw_ahead, "usable_cpus", lambda: 1)
    assert not draws_ahead(AHEAD_MIN_ENVS)
    assert not ShipSimulator(ShipModel(), "paper", 100)._draws_ahead


def test_the_environment_variable_turns_it_off_and_nothing_else(monkeypatch):
    monkeypatch.setattr(draw_ahead, "usable_cpus", lambda: 2)
    monkeypatch.setenv(draw_ahead.SWITCH, "0")
    assert not draws_ahead(AHEAD_MIN_ENVS)
    monkeypatch.setenv(draw_ahead.SWITCH, "1")
    assert draws_ahead(AHEAD_MIN_ENVS)
    monkeypatch.setenv(draw_ahead.SWITCH, "no")
    with pytest.raises(ValueError, match="SHIP_GYM_DRAW_AHEAD must be 0 .off. or 1 .on., got 'no'"):
        gym.make_vec("ShipEstimate-v0", num_envs=2, vectorization_mode="vector_entry_point")


def test_memory_counts_the_helper_s_buffers(monkeypatch):
    monkeypatch.setattr(draw_ahead, "usable_cpus", lambda: 2)
    sim = ShipSimulator(ShipModel(), "paper", AHEAD_MIN_ENVS)
    rng = np.random.default_rng(0)
    sim.start(rng)
    before = sim.nbytes()
    assert sim._ahead is not None
    assert sim._ahead.nbytes == draw_ahead.DEPTH * sim._normals.nbytes
    sim._ahead.drop()
    assert before >= sim._ahead.nbytes + sim._normals.nbytes
