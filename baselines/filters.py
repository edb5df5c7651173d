"""The named Kalman filters of the seed (Section III, Simulations I and II) as filter designs.

Each design is the ``LinearGaussianModel`` a filter *assumes*; the filter itself is
:class:`baselines.estimators.KalmanEstimator`. The true model of an episode is
``env.unwrapped.model.discretize()`` (seed eq. 6/8 with the excitation of eq. 9 as a harmonic
exosystem, ship states [q, q'] first, then [s_i, c_i] per wave component).

* ``kalman-matched`` -- the Bayes-optimal oracle: exactly the env's model and prior x(0) ~ N(m0, P0).
  On the paper sea that model is public. On random and irregular seas it is the *clairvoyant*
  filter: at each episode_start it reads the episode's true sea (F and the wave states) from the
  env it is bound to (privileged). On recorded seas it is the ship's filter given the measured
  excitation as a known input (:mod:`baselines.known_input`).
* ``kalman-paper`` -- the seed's filter: the matched model with x(0/0) = 0, P(0/0) = 100 I on the ship
  states (the wave states known, as matched; privileged on random/irregular seas like matched).
  Here (x(0/0), P(0/0)) is the prior of x(0), updated with z(0).
* ``kalman-mismatched`` -- Simulation II's filter "designed for another variation of the wave excitation":
  on the paper sea it assumes the paper sea's amplitudes and phases at the wave frequency
  :data:`MISMATCH_FREQUENCY_FACTOR` x pi/4 (= pi/5 rad/s, a 10 s instead of an 8 s wave); on random and
  irregular seas it is the paper-sea filter (the design sea of Simulation I). The ship prior is the
  env's, so the wave model is its only error.
* ``kalman-steady-state`` -- the matched (clairvoyant on random/irregular) model with the constant
  gain of the stationary Riccati equation (DARE), from the first step.
* ``kalman-augmented`` -- wave amplitudes and phases estimated as states: the wave states start
  unknown, ``N(0, var I)`` (``ShipModel.replace(wave_prior_var=...)``), the frequencies assumed. Paper sea:
  the true frequencies, var = A^2 / 2 (amplitude scale known, phase uniform). Random sea: the nominal
  sea, three components at the centres of three equal sub-bands of the wave-frequency range, ship
  at rest, var = E[A^2] / 2 of the amplitude range. Irregular sea: the JONSWAP components of the
  mean peak period and rms Hs, ship at rest, var_i = A_i^2 / 2 per component.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ship_gym.model import SHIP_STATES, LinearGaussianModel, ShipModel, sea_independent_part
from ship_gym.task import TaskSpec
from ship_gym.waves import PAPER_SEA, RANDOM_SEA_RANGES, IRREGULAR_SEA_RANGES, irregular_sea_components

MISMATCH_FREQUENCY_FACTOR = 0.8
"""kalman-mismatched on the paper sea assumes the wave frequency 0.8 pi/4 = pi/5 rad/s."""

PAPER_PRIOR_VAR = 100.0
"""The seed's P(0/0) = 100 (Simulation I)."""


# ---------------------------------------------------------------------------------------------
# designs: the model each filter assumes
def matched_design(task: TaskSpec) -> LinearGaussianModel:
    """The env's model. On random/irregular seas a representative with the episode's number of
    components (its F and wave states are replaced by the episode's at every episode_start)."""
    base = task.model
    if task.sea_kind == "paper":
        return base.discretize()
    if task.sea_kind == "recorded":  # the ship alone: the measured forcing is a known input
        return sea_independent_part(base, 0)
    nc = task.n_components
    return base.replace(amplitudes=np.zeros(nc), frequencies=np.ones(nc), phases=np.zeros(nc), speed=0.0,
                        heading=0.0).discretize()


def paper_prior_design(task: TaskSpec) -> LinearGaussianModel:
    """Matched, with the seed's x(0/0) = 0, P(0/0) = 100 I on the ship states."""
    model = matched_design(task)
    m0, P0 = model.m0.copy(), model.P0.copy()
    m0[:SHIP_STATES] = 0.0
    P0[:SHIP_STATES, :] = 0.0
    P0[:, :SHIP_STATES] = 0.0
    P0[:SHIP_STATES, :SHIP_STATES] = PAPER_PRIOR_VAR * np.eye(SHIP_STATES)
    return dataclasses.replace(model, m0=m0, P0=P0)


def mismatched_design(task: TaskSpec) -> LinearGaussianModel:
    base = task.model
    if task.sea_kind == "paper":
        f = MISMATCH_FREQUENCY_FACTOR * np.asarray(base.frequencies)
        return base.replace(frequencies=f).discretize()
    return base.replace(**PAPER_SEA).discretize()


def random_sea_amplitude_power() -> float:
    """``E[A^2]`` of one component of the random sea, A ~ U(lo, hi): ``(hi^3 - lo^3) / (3 (hi - lo))``."""
    lo, hi = RANDOM_SEA_RANGES["amplitude"]
    return (hi**3 - lo**3) / (3 * (hi - lo))


def nominal_random_frequencies(n: int = 3) -> np.ndarray:
    """Centres of n equal sub-bands of the random sea's wave-frequency range."""
    lo, hi = RANDOM_SEA_RANGES["frequency"]
    return lo + (hi - lo) * (np.arange(n) + 0.5) / n


def nominal_irregular_sea(model: ShipModel, n_components: int) -> tuple[np.ndarray, np.ndarray]:
    """``(frequencies, force amplitudes)`` of the JONSWAP sea at the mean Tp and rms Hs of the ranges."""
    h0, h1 = IRREGULAR_SEA_RANGES["hs"]
    t0, t1 = IRREGULAR_SEA_RANGES["tp"]
    hs_rms = np.sqrt((h1**3 - h0**3) / (3 * (h1 - h0)))
    freqs, _, amps = irregular_sea_components(np.array(hs_rms), np.array(0.5 * (t0 + t1)), n_components,
                                              stiffness=model.c)
    return np.ravel(freqs), np.ravel(amps)


def augmented_design(task: TaskSpec) -> LinearGaussianModel:
    base = task.model
    if task.sea_kind == "paper":
        var = float(np.mean(np.square(base.amplitudes))) / 2
        return base.replace(wave_prior_var=var).discretize()
    params = base.ship_parameters()
    if task.design_sea_kind == "random":
        nc = task.n_components
        var = np.full(nc, random_sea_amplitude_power() / 2)
        freqs = nominal_random_frequencies(nc)
    else:
        freqs, amps = nominal_irregular_sea(base, task.n_components)
        var = amps**2 / 2
    params["wave_prior_var"] = 1.0
    lgm = ShipModel(amplitudes=np.zeros(len(freqs)), frequencies=freqs, phases=np.zeros(len(freqs)), **params).discretize()
    P0 = lgm.P0.copy()
    waves = np.arange(SHIP_STATES, lgm.dim_x)
    P0[waves, waves] = np.repeat(var, 2)
    return dataclasses.replace(lgm, P0=P0)
