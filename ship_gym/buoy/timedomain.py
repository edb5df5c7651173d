"""Time-domain buoy motion from the RAOs, and a strap-down IMU.

**Random-phase superposition.** A sea spectrum ``S(w)`` on bins of width ``dw_k`` becomes
components of amplitude ``a_k = sqrt(2 S(w_k) dw_k)``, random phase ``phi_k`` and (short-crested
seas) a direction ``theta_k`` drawn from the cos-2s spreading, one direction per frequency. With
the in-line RAOs ``xi_j(w)`` turned to ``theta_k`` (:func:`ship_gym.buoy.analysis.directional_raos`),

    x_j(t) = Re sum_k c_kj e^{i w_k t},   c_kj = a_k e^{i phi_k} xi_j(w_k, theta_k),

and each time derivative multiplies ``c_kj`` by ``i w_k``, so displacement, velocity,
acceleration and jerk are exact for the components. The variance of ``x_j`` is
``sum |c_kj|^2 / 2``, the spectral moment ``m_0`` on the same bins; over a record of one repeat
period ``2 pi / dw`` (equal bins, no jitter) the sample variance equals it exactly.

**Strap-down IMU** at the CG, Euler angles roll ``phi``, pitch ``theta``, yaw ``psi`` (z-y-x,
body to world ``R = Rz(psi) Ry(theta) Rx(phi)``):

* accelerometers measure the specific force in body axes ``f_b = R^T (x'', y'', z'' + g)``,
  i.e. to first order ``(x'' - g theta, y'' + g phi, g + z'')`` — roll and pitch put gravity on
  the horizontal accelerometers;
* rate gyros measure the body rates ``p = phi' - psi' sin(theta)``,
  ``q = theta' cos(phi) + psi' sin(phi) cos(theta)``, ``r = -theta' sin(phi) + psi' cos(phi) cos(theta)``;
* each channel adds a constant bias (drawn per episode) and white noise (drawn per sample).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..waves import GRAVITY
from .analysis import directional_raos, spreading_function
from .hydrodynamics import interp_linear

from ship_gym.errors import UserInputError

@dataclass(frozen=True)
class IMUModel:
    """Noise (per-sample standard deviation) and bias (per-episode standard deviation) of the IMU."""

    accel_noise: float = 0.01  # m/s^2
    accel_bias: float = 0.02  # m/s^2
    gyro_noise: float = 0.002  # rad/s
    gyro_bias: float = 0.005  # rad/s

    def __post_init__(self):
        for k in ("accel_noise", "accel_bias", "gyro_noise", "gyro_bias"):
            v = getattr(self, k)
            if not (math.isfinite(v) and v >= 0):
                raise UserInputError(f"IMU {k} must be a non-negative number, got {v!r}")

    @property
    def noise_std(self) -> np.ndarray:
        return np.array([self.accel_noise] * 3 + [self.gyro_noise] * 3)

    @property
    def bias_std(self) -> np.ndarray:
        return np.array([self.accel_bias] * 3 + [self.gyro_bias] * 3)


def sample_spread_directions(rng: np.random.Generator, size, heading, spread: float | None, n_grid: int = 721):
    """Directions (rad) drawn from ``D(theta - heading)`` (cos-2s), by inverse CDF on a grid.

    ``heading`` broadcasts against ``size``; ``spread=None`` returns the heading itself.
    """
    u = rng.random(size)
    heading = np.broadcast_to(np.asarray(heading, dtype=float), u.shape) if np.ndim(heading) else heading
    if spread is None:
        return np.zeros(u.shape) + heading
    theta = np.linspace(-np.pi, np.pi, n_grid)
    d = spreading_function(theta, float(spread), normalised=False)  # the CDF is normalised below
    cdf = np.concatenate([[0.0], np.cumsum(0.5 * (d[1:] + d[:-1]) * np.diff(theta))])
    cdf /= cdf[-1]
    return np.interp(u, cdf, theta) + heading


def component_coefficients(omega, amplitude, phase, direction, rao_grid, rao_inline):
    """``c_kj = a_k e^{i phi_k} xi_j(w_k, theta_k)`` for components (broadcast over leading axes):
    the in-line RAOs interpolated linearly (real and imaginary parts) at ``w_k``, then turned to
    ``theta_k``."""
    xi = interp_linear(omega, rao_grid, rao_inline)
    return (amplitude * np.exp(1j * phase))[..., None] * directional_raos(xi, direction)


def motion(t, omega, coeffs, order: int = 0):
    """``d^order/dt^order`` of ``x_j(t) = Re sum_k c_kj e^{i w_k t}``.

    ``t`` (T,) with ``omega`` (K,) and ``coeffs`` (K, 6) gives (T, 6); batched ``t`` (n,),
    ``omega`` (n, K), ``coeffs`` (n, K, 6) gives (n, 6).
    """
    t = np.asarray(t, dtype=float)
    if omega.ndim == 1:
        e = np.exp(1j * np.outer(t, omega)) * (1j * omega) ** order
        return np.real(e @ coeffs)
    e = np.exp(1j * omega * t[:, None]) * (1j * omega) ** order
    return np.real(np.einsum("nk,nkj->nj", e, coeffs))


def imu_clean(disp, vel, acc, g: float = GRAVITY) -> np.ndarray:
    """Noise-free IMU channels ``(..., 6)`` by the exact strap-down kinematics (module docstring):
    three specific forces ``f_b`` and three body rates."""
    phi, theta, psi = disp[..., 3], disp[..., 4], disp[..., 5]
    dphi, dtheta, dpsi = vel[..., 3], vel[..., 4], vel[..., 5]
    cf, sf, ct, st, cp, sp = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta), np.cos(psi), np.sin(psi)
    fx, fy, fz = acc[..., 0], acc[..., 1], acc[..., 2] + g
    # rows of R^T = columns of R = Rz Ry Rx
    b0 = ct * cp * fx + ct * sp * fy - st * fz
    b1 = (sf * st * cp - cf * sp) * fx + (sf * st * sp + cf * cp) * fy + sf * ct * fz
    b2 = (cf * st * cp + sf * sp) * fx + (cf * st * sp - sf * cp) * fy + cf * ct * fz
    p = dphi - dpsi * st
    q = dtheta * cf + dpsi * sf * ct
    r = -dtheta * sf + dpsi * cf * ct
    return np.stack([b0, b1, b2, p, q, r], axis=-1)


def bins(omega_lo: float, omega_hi: float, n: int):
    """Equal bins on ``[omega_lo, omega_hi]``: ``(centres, width)``."""
    dw = (omega_hi - omega_lo) / n
    return omega_lo + dw * (np.arange(n) + 0.5), dw


def simulate(
    rng: np.random.Generator,
    spectrum_fn,
    rao_grid,
    rao_inline,
    t,
    omega_lo: float,
    omega_hi: float,
    n_components: int = 256,
    heading: float = 0.0,
    spread: float | None = None,
    jitter: bool = True,
    imu: IMUModel | None = None,
    g: float = GRAVITY,
) -> dict:
    """A time record of the 6-DOF motion (and IMU) in a sea ``spectrum_fn(omega)``.

    Returns a dict with ``t``, ``displacement``, ``velocity``, ``acceleration``, ``jerk`` (each (T, 6)),
    the components (``omega``, ``amplitude``, ``phase``, ``direction``, ``coeffs``) and, if ``imu``
    is given, ``imu`` (T, 6) measurements and ``imu_bias``. With ``jitter`` each component sits at a
    uniformly random point of its bin (the record then never repeats).
    """
    centres, dw = bins(omega_lo, omega_hi, n_components)
    omega = centres + (rng.uniform(-0.5, 0.5, n_components) * dw if jitter else 0.0)
    amp = np.sqrt(2.0 * spectrum_fn(omega) * dw)
    phase = rng.uniform(0.0, 2 * np.pi, n_components)
    direction = sample_spread_directions(rng, n_components, heading, spread)
    c = component_coefficients(omega, amp, phase, direction, np.asarray(rao_grid), np.asarray(rao_inline))
    out = {"t": np.asarray(t, dtype=float), "omega": omega, "amplitude": amp, "phase": phase, "direction": direction, "coeffs": c}
    for order, name in enumerate(("displacement", "velocity", "acceleration", "jerk")):
        out[name] = motion(t, omega, c, order)
    out["elevation"] = motion(t, omega, (amp * np.exp(1j * phase))[:, None])[:, 0]  # a unit RAO: the surface at the buoy
    if imu is not None:
        bias = rng.normal(0.0, 1.0, 6) * imu.bias_std
        noise = rng.normal(0.0, 1.0, (len(out["t"]), 6)) * imu.noise_std
        out["imu_bias"] = bias
        out["imu"] = imu_clean(out["displacement"], out["velocity"], out["acceleration"], g) + bias + noise
    return out
