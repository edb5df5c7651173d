"""Ship position estimation: ``ShipEstimate-v0``, ``ShipEstimateRandomSea-v0``, ``ShipEstimateIrregular-v0``, ``ShipEstimateRecorded-v0``.

## Description
Seed Simulation I. A ship ``a q'' + b q' + c q = xi_e(t) + w(t)`` (eq. 1, 8) driven by the wave
excitation of eq. (9) is measured as ``z(k) = q(k) + v(k)`` every dt = 0.5 s; the estimator sees
nothing but the measurements and reports its estimate of the state ``x(k) = [q, q']`` (eq. 7).
The model is the exact discretization of ``ship_gym.model`` (F by matrix exponential, Q by the
Van Loan integral).

## Spaces
Observation: ``Box(-inf, inf, (1,), float32)``, the measurement z(k).
Action: ``Box(-1e4, 1e4, (2,), float32)``, the estimate ``[q_hat(k|k), q'_hat(k|k)]`` of the
state at the time of the last observation.

## Rewards
``-(q_hat(k|k) - q(k))^2``: minus the squared position error (the velocity estimate is reported
and scored by the evaluation, not rewarded).

## Starting State
``x(0) ~ N(0, I)`` for the ship; wave states at their true values (the sea of the episode).
Seas: ``paper`` = eq. (9); ``random`` = three components, frequency, amplitude, phase, ship speed
and heading drawn per episode (``ship_gym.waves.RANDOM_SEA_RANGES``); ``irregular`` = a JONSWAP sea
of random Hs and Tp in 12 equal-energy components with Froude-Krylov heave excitation;
``recorded`` = a measured sea, the ship at rest (``ship_gym.envs.recorded``): a 100-s window of the
Froude-Krylov excitation of one of three surface-elevation records read from the installed py3wafo
distribution (the extra ``records``): Gullfaks C, North Sea, 24 Dec 1989, laser, 2.5 Hz (STATOIL;
non-commercial use only); Poseidon platform off Yura, Japan Sea, 24-25 Nov 1987, 1 Hz (Ship
Research Institute, Japan; non-commercial use only); WAT 1.1's sample sea, 4 Hz (source unknown;
GPL-3.0 as py3wafo). Training seeds draw windows from the first 75 % of each record, seeds from
``EVAL_SEED`` on from the last 25 % (``ship_gym.records``).

## Episode End
Truncation after 200 steps (100 s) through ``max_episode_steps``; the ship never terminates (a
recorded episode is its window: the env truncates it there itself).

## Arguments
Any ``ShipModel`` field (``a, b, c, amplitudes, frequencies, phases, speed, heading, process_noise,
measurement_noise, dt, initial_mean, initial_var, wave_prior_var``; the sea fields only on the paper
sea), ``sea`` and ``render_mode`` ("rgb_array" or "human"); the native vector env adds
``num_envs``, ``max_episode_steps`` and ``autoreset_mode`` (NEXT_STEP, the default, or SAME_STEP:
``ship_gym.autoreset``). Numbers are int or float (numpy ones too), never bool or str; a bad argument, ``horizon`` among them (an Estimate id has none), is a
ValueError naming it; an unknown one a TypeError in Python's wording, listing the valid names. A
sample period at or beyond ``pi / max(sqrt(c/a), b/a)`` (5.24 s by default) is refused:
``gym.make("ShipEstimate-v0", dt=0.25, measurement_noise=0.2)``.
``info["state"]`` is the true ``[q, q']`` at the returned observation; ``info["sea"]`` the
episode's sea (``ShipModel.sea_vector``; on a recorded sea ``[record, t0, u(0..200)]``, the window's
excitation), for privileged estimators only.

## Version History
* v0: initial version.
"""

from __future__ import annotations

from gymnasium.vector import AutoresetMode

from ship_gym.envs.base import ShipEnv, ShipVectorEnv, estimate_kwargs, refuse_argument


class ShipEstimateEnv(ShipEnv):
    __doc__ = __doc__

    def __init__(self, sea: str = "paper", render_mode: str | None = None, **model_kwargs):
        super().__init__(sea=sea, horizon=None, render_mode=render_mode,
                         **estimate_kwargs(refuse_argument(type(self), model_kwargs, "lead_time")))


class ShipEstimateVectorEnv(ShipVectorEnv):
    __doc__ = __doc__

    def __init__(self, num_envs: int = 1, sea: str = "paper", max_episode_steps: int | None = None,
                 render_mode: str | None = None, autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
                 **model_kwargs):
        super().__init__(num_envs=num_envs, sea=sea, horizon=None, max_episode_steps=max_episode_steps,
                         render_mode=render_mode, autoreset_mode=autoreset_mode,
                         **estimate_kwargs(refuse_argument(type(self), model_kwargs, "lead_time")))
