"""The adaptive Lainiotis partitioned filter of the seed (Section III, refs [8], [9]) as a bank design.

The sea is unknown; the filter partitions it into candidate seas theta_i and runs one Kalman filter
per candidate, weighting them by their innovation likelihoods (``baselines.estimators`` has the
recursion). The candidates here are a grid of *encounter frequencies* ``omega_1 < ... < omega_G``
(geometric, :func:`frequency_grid`): hypothesis i is the ship model with one harmonic excitation
component at ``omega_i`` whose amplitude and phase are unknown states (augmented, prior
``N(0, var I)`` on ``[s, c]`` with var the expected excitation power ``E[sum_j A_j^2] / 2`` of the sea
kind), plus a small white process noise ``q_w`` on ``s`` and ``c`` (a random-walk drift of amplitude and
phase) so that a hypothesis between grid points, or a sea of several components, can still be
followed. The ship parameters, the process noise on the ship and R are the env's.

Grids (rad/s) and q_w (:data:`GRIDS`): the paper sea (ship at rest) spans the wave-frequency range
of the random sea; the random and irregular seas span the encounter frequencies that speed and
heading produce. The discrete process noise is exact: ``van_loan`` of ``A`` with the noise input
``[G sqrt(q_c), sqrt(q_w) I_waves]``.
"""

from __future__ import annotations

import numpy as np

from baselines.filters import random_sea_amplitude_power
from ship_gym.errors import UserInputError
from ship_gym.model import SHIP_STATES, LinearGaussianModel, ShipModel, van_loan
from ship_gym.task import TaskSpec
from ship_gym.waves import sample_irregular_sea

GRIDS = {
    # sea kind: (lowest, highest encounter frequency (rad/s), number of hypotheses, q_w (m^2 s^-5))
    "paper": (0.35, 1.2, 16, 3e-3),
    "random": (0.1, 2.5, 24, 1e-2),
    "irregular": (0.1, 2.5, 24, 1e-3),
}
"""q_w per sea kind, picked from {1e-3, 3e-3, 1e-2} by 300 Predict episodes of seed 1 (not the
evaluation seed); a wider sweep over 1e-4 .. 3e-2 moved the position MSE by less than 0.6 dB."""


def frequency_grid(lo: float, hi: float, n: int) -> np.ndarray:
    """``n`` geometrically spaced frequencies on ``[lo, hi]`` (equal relative resolution)."""
    if not (0 < lo < hi) or n < 1:
        raise UserInputError(f"need 0 < lo < hi and n >= 1, got lo={lo}, hi={hi}, n={n}")
    return np.geomspace(lo, hi, n) if n > 1 else np.array([np.sqrt(lo * hi)])


def excitation_power(task: TaskSpec, draws: int = 4096) -> float:
    """``E[sum_j A_j^2] / 2``, the variance of the wave force, for the id's sea kind (irregular: Monte
    Carlo over Hs and Tp with a fixed seed)."""
    if task.design_sea_kind == "paper":
        return float(np.sum(np.square(task.model.amplitudes))) / 2
    if task.design_sea_kind == "random":
        return task.n_components * random_sea_amplitude_power() / 2
    sea = sample_irregular_sea(np.random.default_rng(0), draws, stiffness=task.model.c,
                               n_components=task.n_components)
    return float(np.mean(np.sum(np.square(sea["amplitudes"]), axis=-1))) / 2


def harmonic_hypothesis(base: ShipModel, omega: float, var: float, q_w: float) -> LinearGaussianModel:
    """Ship + one harmonic component at encounter frequency ``omega``: wave states ``N(0, var I)``,
    white noise of intensity ``q_w`` on each wave state (exact Van Loan discretization)."""
    model = ShipModel(amplitudes=(0.0,), frequencies=(omega,), phases=(0.0,),
                      **{**base.ship_parameters(), "speed": 0.0, "heading": 0.0, "wave_prior_var": var})
    lgm = model.discretize()
    A, G, qc = model.continuous()
    L = np.zeros((model.dim_x, 1 + model.dim_x - SHIP_STATES))
    L[:, :1] = G * np.sqrt(qc)
    L[SHIP_STATES:, 1:] = np.sqrt(q_w) * np.eye(model.dim_x - SHIP_STATES)
    F, Q = van_loan(A, L, model.dt)
    return LinearGaussianModel(F, lgm.H, Q, lgm.R, lgm.m0, lgm.P0)


def lainiotis_bank(task: TaskSpec, grid: tuple | None = None) -> tuple[LinearGaussianModel, np.ndarray]:
    """The bank's stacked models and its frequency grid."""
    lo, hi, n, q_w = GRIDS[task.design_sea_kind] if grid is None else grid
    omegas = frequency_grid(lo, hi, n)
    var = excitation_power(task)
    models = [harmonic_hypothesis(task.model, w, var, q_w) for w in omegas]
    return LinearGaussianModel.stack(models), omegas
