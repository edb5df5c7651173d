"""Hydrodynamic coefficients of an axisymmetric buoy: one interface, two sources.

:func:`coefficients` returns :class:`HydroCoefficients` — added mass ``A(w)``, radiation damping
``B(w)`` (6x6, about the centre of gravity) and the wave excitation ``X(w)`` per metre of wave
amplitude for waves travelling toward +x (heading 0), complex in the convention
``f(t) = Re{X e^{i w t}}`` with the elevation ``eta = Re{zeta e^{i(w t - k x)}}`` — from

* ``source="closed-form"`` (:func:`closed_form`, instant), or
* ``source="capytaine"`` (:func:`capytaine_coefficients`, the BEM solver; optional extra
  ``pip install capytaine``; results cached on disk under ``$SHIP_GYM_CACHE/capytaine``,
  default ``~/.cache/ship-gym/capytaine``).

Deep water throughout, ``k = w^2 / g``. By axial symmetry only surge, heave and pitch are solved;
sway/roll follow (``A22 = A11``, ``A44 = A55``, ``A24 = -A15``) and yaw has no potential-flow
coefficients.

Closed form (section areas ``A(z)`` and annuli ``r_i..r_o`` of the immersed hull, ``z <= 0``
measured from the free surface, ``z_G`` the CG, ``s`` the height above the keel):

* **Froude-Krylov** forces integrate the incident pressure ``p = rho g zeta e^{kz} e^{-ikx}``
  over the wetted hull exactly, via the divergence theorem and per-section Bessel integrals
  ``S(z) = int e^{-ikx} dA = (2 pi/k) [r J1(kr)]_{r_i}^{r_o}`` and
  ``Q(z) = int x e^{-ikx} dA = -(2 pi i/k) [r^2 J2(kr)]_{r_i}^{r_o}``:
  ``F1 = i rho g k int e^{kz} S dz``,
  ``F5 = rho g (int e^{kz} [ik (z - z_G) S + k Q] dz - Q(0))``,
  heave (long-wave sections) ``F3 = rho g (A_wp - k int e^{kz} A dz)`` (``= rho g A_wp e^{-kT}`` for a cylinder).
* **Surge/pitch added mass and diffraction**: strip theory with a keel end correction,
  ``a(z) = rho C_a(s) A(z)``, ``C_a(s) = 1 - exp(-s / (0.5 R_eq))``;
  ``A11 = int a dz``, ``A15 = int a (z - z_G) dz``,
  ``A55 = int a (z - z_G)^2 dz + 0.25 rho R_eq^5 / (1 + 0.5 tau)`` (the keel disc's rotation);
  diffraction (G. I. Taylor long-wave) ``F1_D = i rho w^2 int C_a e^{kz} S dz`` and its moment.
* **Heave added mass**, fitted to Capytaine 3.0 for vertical cylinders (0.1 <= T/R <= 20,
  0.01 <= kR <= 2.5; max error 7 %, rms 2.8 %):
  ``A33 = rho R_eq^3 [2.035 + 0.812 / (1 + 1.620 tau) - 1.825 (1 - e^{-0.932 kR}) e^{-0.418 kR tau}]``
  with ``R_eq = sqrt(A_max / pi)`` (largest immersed section) and ``tau = T_h / R_eq``, ``T_h`` the
  mean depth of the downward-facing horizontal projection (the keel depth for a cylinder).
  Heave diffraction ``F3_D = -w^2 A33 e^{-k T_h}``, so ``X3 = (rho g A_wp - w^2 A33) e^{-kT}`` for a
  cylinder (within a few % of Capytaine up to the excitation's zero near ``w^2 = C33/A33``).
* **Radiation damping** from the excitation by the Haskind relation (deep water, axisymmetric):
  ``B33 = w^3 |X3|^2 / (2 rho g^3)``, ``B_ij = w^3 Re(X_i X_j*) / (4 rho g^3)`` for i, j in {1, 5}.

Measured against Capytaine (see docs/buoy.md): surge excitation within 10 % for kR <= 0.8, pitch
excitation within about 20 %, pitch added mass within -10/+60 % (worst at T/R ~ 2; a slender spar
or a flat disc within 5 %).

**Domain** (:func:`closed_form_domain`), for ``0.01 rad/s <= w`` and ``k R_eq <= 2.5``:

* a vertical circular cylinder below the waterline: the immersed radius varies by at most
  ``T tan(1 deg)`` from keel to waterline (walls within 1 deg of vertical; a stack of cylinders
  or near-vertical frusta qualifies if it keeps to that): ``A33`` within 15 % of Capytaine and
  the heave natural period within 1 % (0.5 <= T/R <= 8 measured); or
* a single immersed toroid, the seed's other family, a coarser approximation (its hole is
  ignored): ``A33`` 15-25 % high for ``k R_eq <= 1.25`` (Capytaine's changes sign near
  ``k R_eq = 2``, the closed form's does not), the heave natural period 2.8 % long.

Beyond it the fit's one length ``R_eq`` no longer describes the hull (a cone-ended hull of stacked
frusta, a cylinder walled 10 deg off vertical: docs/benchmarks/buoy-capytaine.md).

Viscous damping (:func:`viscous_damping_matrix`): linear, per DOF, from ``Body.viscous_damping``
— fraction of critical for heave, roll, pitch, a decay rate (1/s) times the inertia for surge, sway, yaw.
Surge and sway damping act on the velocity *relative to the water*, ``F = -B_v (x' - U)`` with ``U``
the incident particle velocity averaged over the immersed volume (:func:`mean_particle_velocity`);
the fluid part ``B_v U`` is an excitation (:func:`viscous_excitation`), so that in long waves the
buoy drifts with the particles (surge RAO ``-> -i``) instead of being held back by a drag on its
absolute velocity, which no restoring force balances.
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
import os
from dataclasses import dataclass

import numpy as np
from scipy.special import j1, jv

from ..io import atomic_write
from ..waves import GRAVITY
from .geometry import Body, Frustum, Toroid
from .hydrostatics import hydrostatics

from ship_gym.errors import UserInputError

SOURCES = ("closed-form", "capytaine")


class MissingExtraError(UserInputError, ImportError):
    """The Capytaine source asked for without its optional extra: the user's setup to fix (an ``ImportError`` too)."""


_A33_FIT = (2.03495165, 0.81203964, 1.6197927, 1.82509318, 0.93178352, 0.41849633)
FIT_KR_MAX = 2.5  # top of the kR range the heave added mass was fitted over (module docstring)
WALL_ANGLE_MAX_DEG = 1.0  # the closed form's domain: immersed walls within this angle of vertical
_END_LENGTH = 0.5  # keel end-effect length, in units of R_eq
_DISC_PITCH = 0.25  # keel-disc rotational added inertia, in rho R_eq^5


@dataclass(frozen=True)
class HydroCoefficients:
    """Frequency-dependent coefficients about the CG; arrays over ``omega`` first."""

    omega: np.ndarray  # (n,) rad/s
    added_mass: np.ndarray  # (n, 6, 6)
    radiation_damping: np.ndarray  # (n, 6, 6)
    excitation: np.ndarray  # (n, 6) complex, N (or N m) per m of wave amplitude, heading 0
    source: str

    def interpolate(self, omega) -> "HydroCoefficients":
        """Linear interpolation onto another grid (:func:`interp_linear`)."""
        w = np.asarray(omega, dtype=float)
        A, B, X = (interp_linear(w, self.omega, y) for y in (self.added_mass, self.radiation_damping, self.excitation))
        return HydroCoefficients(w, A, B, X, self.source)


def interp_linear(x, grid, values) -> np.ndarray:
    """Piecewise-linear interpolation of tabulated ``values (n_grid, ...)`` at the points ``x (...)``,
    giving ``x.shape + values.shape[1:]``; complex values have their real and imaginary parts
    interpolated separately (``np.interp`` per column, constant beyond the ends of ``grid``)."""
    x = np.asarray(x, dtype=float)
    values = np.asarray(values)
    table = np.ascontiguousarray(values.reshape(len(grid), -1), dtype=complex if np.iscomplexobj(values) else float)
    # a complex column is a (real, imaginary) pair of float columns; a loop over columns, never over points
    out = np.stack([np.interp(np.ravel(x), grid, col) for col in table.view(float).T], axis=1)
    return out.view(table.dtype).reshape(x.shape + values.shape[1:])


def _check_omega(omega) -> np.ndarray:
    w = np.atleast_1d(np.asarray(omega, dtype=float))
    if w.ndim != 1 or w.size == 0 or not np.all(np.isfinite(w)) or np.any(w <= 0):
        raise UserInputError("wave frequencies must be a non-empty 1-D array of positive finite values (rad/s)")
    return w


def _fill_symmetric(w, added_mass, damping, excitation, source) -> HydroCoefficients:
    """The 6x6 coefficients of a body of revolution from its ``(11, 15, 33, 55)`` entries of added
    mass and damping and its ``(X1, X3, X5)`` excitation (module docstring)."""
    n = len(w)
    A = np.zeros((n, 6, 6))
    B = np.zeros((n, 6, 6))
    for M, (m11, m15, m33, m55) in ((A, added_mass), (B, damping)):
        M[:, 0, 0] = M[:, 1, 1] = m11
        M[:, 2, 2] = m33
        M[:, 3, 3] = M[:, 4, 4] = m55
        M[:, 0, 4] = M[:, 4, 0] = m15
        M[:, 1, 3] = M[:, 3, 1] = -m15
    X = np.zeros((n, 6), dtype=complex)
    X[:, 0], X[:, 2], X[:, 4] = excitation
    return HydroCoefficients(w, A, B, X, source)


def _keel_projection(body: Body) -> tuple[float, float]:
    """``(R_eq, T_h)``: radius of the largest immersed section and mean depth of the downward projection."""
    draft = body.equilibrium_draft
    z = np.linspace(0.0, draft, 801)
    area, _ = body.section(z)
    run = np.maximum.accumulate(area)
    depth = draft - z
    first = run[0] * depth[0]
    rest = np.sum(np.diff(run) * 0.5 * (depth[1:] + depth[:-1]))
    a_max = run[-1]
    return math.sqrt(a_max / math.pi), (first + rest) / a_max


def _section_s(k, ri, ro):
    """``S = int e^{-ikx} dA = (2 pi / k) [r J1(kr)]_{r_i}^{r_o}`` over an annulus (``-> A`` as ``k -> 0``)."""
    return (2 * np.pi / k) * (ro * j1(k * ro) - ri * j1(k * ri))


def closed_form_max_frequency(body: Body, g: float = GRAVITY) -> float:
    """Top of the closed form's fitted range, ``k R_eq = 2.5``: ``w_max = sqrt(2.5 g / R_eq)`` (rad/s)."""
    return math.sqrt(FIT_KR_MAX * g / _keel_projection(body)[0])


def closed_form_domain(body: Body) -> str | None:
    """Why ``body`` lies outside the closed form's domain (module docstring), or ``None`` inside it:
    a single immersed :class:`Toroid`, or an immersed radius ``r(z) = sqrt(A(z) / pi)`` that varies
    by at most ``T tan(WALL_ANGLE_MAX_DEG)`` over ``0 <= z <= T``."""
    draft = body.equilibrium_draft
    immersed = [p for p in body.parts if p.bottom < draft]
    if any(isinstance(p, Toroid) for p in immersed):
        return None if len(immersed) == 1 else "a toroid immersed together with other parts"
    z = np.linspace(0.0, draft, 801)
    radius = np.sqrt(body.section(z)[0] / np.pi)
    allowed = draft * math.tan(math.radians(WALL_ANGLE_MAX_DEG))
    if radius.max() - radius.min() > allowed:
        return (
            f"its immersed radius runs from {radius.min():.3g} m to {radius.max():.3g} m, more than "
            f"draft x tan({WALL_ANGLE_MAX_DEG:g} deg) = {allowed:.3g} m: the closed form holds for vertical "
            f"cylinders (walls within {WALL_ANGLE_MAX_DEG:g} deg of vertical) and single toroids"
        )
    return None


def heave_added_mass_coefficient(kr, tau):
    """``A33 / (rho R^3)`` of the closed form (see the module docstring)."""
    c = _A33_FIT
    kr = np.asarray(kr, dtype=float)
    return c[0] + c[1] / (1 + c[2] * tau) - c[3] * (1 - np.exp(-c[4] * kr)) * np.exp(-c[5] * kr * tau)


def closed_form(body: Body, omega, g: float = GRAVITY) -> HydroCoefficients:
    """Closed-form coefficients (module docstring) at frequencies ``omega`` (rad/s)."""
    w = _check_omega(omega)
    rho = body.rho
    draft = body.equilibrium_draft
    zg = body.kg_value - draft
    r_eq, t_h = _keel_projection(body)
    tau = t_h / r_eq
    zk, wq, ri, ro = body.nodes(0.0, draft)  # hull frame (height above keel)
    z = zk - draft  # free-surface frame
    area = np.pi * (ro**2 - ri**2)
    ca = 1.0 - np.exp(-zk / (_END_LENGTH * r_eq))
    lever = z - zg
    k = (w**2 / g)[:, None]
    ez = np.exp(k * z)

    def bessel_q(kk, rin, rout):
        return -(2j * np.pi / kk) * (rout**2 * jv(2, kk * rout) - rin**2 * jv(2, kk * rin))

    S = _section_s(k, ri, ro)
    Q = bessel_q(k, ri, ro)
    wl = np.array([draft])
    q0 = np.zeros(len(w), dtype=complex)
    for pri, pro in body.part_sections(wl):
        if pro[0] > 0:
            q0 += bessel_q(k[:, 0], pri[0], pro[0])
    a_wp = body.section(wl)[0][0]

    # added mass (frequency independent except heave)
    a11 = rho * np.sum(wq * ca * area)
    a15 = rho * np.sum(wq * ca * area * lever)
    a55 = rho * np.sum(wq * ca * area * lever**2) + _DISC_PITCH * rho * r_eq**5 / (1 + 0.5 * tau)
    a33 = rho * r_eq**3 * heave_added_mass_coefficient(k[:, 0] * r_eq, tau)

    w2 = w**2
    x1 = 1j * rho * (g * k[:, 0] * np.sum(wq * ez * S, axis=1) + w2 * np.sum(wq * ca * ez * S, axis=1))
    x5 = rho * g * (np.sum(wq * ez * (1j * k * lever * S + k * Q), axis=1) - q0)
    x5 = x5 + 1j * rho * w2 * np.sum(wq * ca * ez * S * lever, axis=1)
    fk3 = rho * g * (a_wp - k[:, 0] * np.sum(wq * ez * area, axis=1))
    x3 = (fk3 - w2 * a33 * np.exp(-k[:, 0] * t_h)).astype(complex)

    c = w**3 / (4 * rho * g**3)
    b11 = c * np.abs(x1) ** 2
    b55 = c * np.abs(x5) ** 2
    b15 = c * np.real(x1 * np.conj(x5))
    b33 = 2 * c * np.abs(x3) ** 2
    return _fill_symmetric(w, (a11, a15, a33, a55), (b11, b15, b33, b55), (x1, x3, x5), "closed-form")


# --- Capytaine -----------------------------------------------------------------------------------


def cache_dir() -> str:
    """Directory of cached BEM results: ``$SHIP_GYM_CACHE/capytaine`` or ``~/.cache/ship-gym/capytaine``."""
    root = os.environ.get("SHIP_GYM_CACHE") or os.path.join(os.path.expanduser("~"), ".cache", "ship-gym")
    return os.path.join(root, "capytaine")


def _meridian(body: Body, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Immersed meridian ``(r, z)`` (free-surface frame) from the keel up to the waterline, and the lid radii."""
    draft = body.equilibrium_draft
    parts = sorted(body.parts, key=lambda p: p.bottom)
    immersed = [p for p in parts if p.bottom < draft]
    if any(isinstance(p, Toroid) for p in immersed):
        if len(immersed) != 1:
            raise UserInputError("Capytaine meshing supports a single immersed toroid or a stack of cylinders/frusta")
        tor = immersed[0]
        pts = tor.profile(draft, h)
        ri, ro = tor.section(np.array([draft]))
        lid = (float(ri[0]), float(ro[0]))
    else:
        pts_list, r_prev, top_prev = [], 0.0, 0.0
        for i, p in enumerate(immersed):
            if i and abs(p.bottom - top_prev) > 1e-9:
                raise UserInputError("Capytaine meshing needs contiguous parts (each part's bottom on the previous top)")
            prof = p.profile(draft, h)
            r_bot = prof[0, 0] if not isinstance(p, Frustum) else p.radius_bottom
            if i:
                on_bottom = prof[:, 1] == p.bottom
                if r_bot >= r_prev:
                    prof = np.r_[prof[on_bottom & (prof[:, 0] > r_prev)], prof[~on_bottom]]
                else:
                    n = max(2, math.ceil((r_prev - r_bot) / h))
                    step = np.c_[np.linspace(r_prev, r_bot, n + 1)[1:], np.full(n, p.bottom)]
                    prof = np.r_[step, prof[~on_bottom]]
            pts_list.append(prof)
            r_prev, top_prev = float(prof[-1, 0]), p.top
        pts = np.concatenate(pts_list)
        lid = (0.0, float(pts[-1, 0]))
    pts = np.c_[pts[:, 0], pts[:, 1] - draft]
    keep = np.r_[True, np.any(np.abs(np.diff(pts, axis=0)) > 1e-12, axis=1)]
    return pts[keep], np.array(lid)


def _rotation_mesh(pts: np.ndarray, n: int):
    from capytaine.meshes.meshes import Mesh
    from capytaine.meshes.symmetric_meshes import RotationSymmetricMesh

    th = 2 * np.pi / n
    p0 = np.c_[pts[:, 0], np.zeros(len(pts)), pts[:, 1]]
    p1 = np.c_[pts[:, 0] * np.cos(th), pts[:, 0] * np.sin(th), pts[:, 1]]
    m = len(pts)
    faces = np.array([(i, m + i, m + i + 1, i + 1) for i in range(m - 1)])
    return RotationSymmetricMesh(wedge=Mesh(vertices=np.r_[p0, p1], faces=faces), n=n)


def capytaine_coefficients(
    body: Body,
    omega,
    g: float = GRAVITY,
    panel_size: float | None = None,
    n_theta: int = 24,
    lid: bool = True,
    use_cache: bool = True,
) -> HydroCoefficients:
    """BEM coefficients by Capytaine (deep water) at ``omega``, cached on disk.

    The immersed hull is meshed directly from its meridian (no clipping at z = 0) as a
    rotation-symmetric mesh of ``n_theta`` sectors, radii scaled by
    ``sqrt((2 pi / n) / sin(2 pi / n))`` so that polygonal sections keep the circle's area; a lid
    slightly below the free surface removes the irregular frequencies. Default panel size:
    ``max(min(T, R_max) / 5, T / 100)``.
    """
    w = _check_omega(omega)
    try:
        import capytaine as cpt
    except ImportError as exc:  # pragma: no cover - depends on the extra
        raise MissingExtraError("the Capytaine source needs the optional extra: pip install 'ship-gym[bem]'") from exc
    draft = body.equilibrium_draft
    if panel_size is None:
        panel_size = max(min(draft, body.max_radius) / 5, draft / 100)
    pts, lid_r = _meridian(body, panel_size)
    scale = math.sqrt((2 * math.pi / n_theta) / math.sin(2 * math.pi / n_theta))
    pts = np.c_[pts[:, 0] * scale, pts[:, 1]]
    lid_r = lid_r * scale
    zg = body.kg_value - draft
    key = json.dumps(
        {
            "v": cpt.__version__,
            "pts": np.round(pts, 9).tolist(),
            "n": n_theta,
            "lid": bool(lid),
            "zg": round(zg, 9),
            "rho": body.rho,
            "g": g,
            "w": np.round(w, 12).tolist(),
        },
        sort_keys=True,
    )
    digest = hashlib.sha256(key.encode()).hexdigest()[:24]
    path = os.path.join(cache_dir(), f"{digest}.npz")
    if use_cache and os.path.exists(path):
        with np.load(path) as d:
            return HydroCoefficients(d["omega"], d["A"], d["B"], d["X"], "capytaine")

    logging.getLogger("capytaine").setLevel(logging.ERROR)
    hull = _rotation_mesh(pts, n_theta)
    lid_mesh = None
    if lid:
        eps = 0.02 * min(draft, lid_r[1])
        nr = max(2, math.ceil((lid_r[1] - lid_r[0]) / panel_size))
        lid_pts = np.c_[np.linspace(lid_r[0], lid_r[1], nr + 1), np.full(nr + 1, -eps)]
        if lid_r[0] == 0.0:
            lid_pts = lid_pts[::-1]
        lid_mesh = _rotation_mesh(lid_pts, n_theta)
    cg = (0.0, 0.0, zg)
    fb = cpt.FloatingBody(
        mesh=hull,
        lid_mesh=lid_mesh,
        dofs=cpt.rigid_body_dofs(only=("Surge", "Heave", "Pitch"), rotation_center=cg),
        center_of_mass=cg,
        mass=body.total_mass,
        name=body.name,
    )
    problems = []
    for om in w:
        problems += [cpt.RadiationProblem(body=fb, omega=om, radiating_dof=d, rho=body.rho, g=g) for d in ("Surge", "Heave", "Pitch")]
        problems.append(cpt.DiffractionProblem(body=fb, omega=om, wave_direction=0.0, rho=body.rho, g=g))
    results = cpt.BEMSolver().solve_all(problems, progress_bar=False)
    ds = cpt.assemble_dataset(results, hydrostatics=False).sel(omega=w)

    def entries(name):
        """The ``(11, 15, 33, 55)`` entries of ``name``, the surge-pitch coupling symmetrised."""
        def m(i, j):
            return ds[name].sel(radiating_dof=i, influenced_dof=j).values.astype(float)

        return m("Surge", "Surge"), 0.5 * (m("Surge", "Pitch") + m("Pitch", "Surge")), m("Heave", "Heave"), m("Pitch", "Pitch")

    exc = np.conj((ds["Froude_Krylov_force"] + ds["diffraction_force"]).squeeze())
    x = [np.asarray(exc.sel(influenced_dof=d).values, dtype=complex).reshape(-1) for d in ("Surge", "Heave", "Pitch")]
    coeffs = _fill_symmetric(w, entries("added_mass"), entries("radiation_damping"), x, "capytaine")
    if use_cache:
        atomic_write(path, lambda fh: np.savez(fh, omega=w, A=coeffs.added_mass, B=coeffs.radiation_damping,
                                               X=coeffs.excitation))
    return coeffs


def coefficients(body: Body, omega, source: str = "closed-form", g: float = GRAVITY, **kwargs) -> HydroCoefficients:
    """Coefficients from ``source`` (``"closed-form"`` or ``"capytaine"``)."""
    if source == "closed-form":
        if kwargs:
            raise UserInputError(f"closed-form coefficients take no options, got {sorted(kwargs)}")
        return closed_form(body, omega, g)
    if source == "capytaine":
        return capytaine_coefficients(body, omega, g, **kwargs)
    raise UserInputError(f"unknown hydrodynamic source {source!r}; choose one of {SOURCES}")


# --- natural periods and viscous damping ---------------------------------------------------------


def _natural_frequency(w, inertia, stiffness):
    """Root of ``w^2 inertia(w) = stiffness`` on the grid (linear interpolation), or nan."""
    f = w**2 * inertia - stiffness
    idx = np.nonzero(np.diff(np.sign(f)) != 0)[0]
    if stiffness <= 0 or len(idx) == 0:
        return float("nan")
    i = idx[0]
    return float(w[i] - f[i] * (w[i + 1] - w[i]) / (f[i + 1] - f[i]))


def _pitch_inertia(M: np.ndarray, A: np.ndarray) -> np.ndarray:
    """Pitch inertia with surge eliminated (free in surge), per frequency:
    ``(I55 + A55) - A15^2 / (m + A11)`` (roll identical)."""
    return (M[4, 4] + A[:, 4, 4]) - A[:, 0, 4] ** 2 / (M[0, 0] + A[:, 0, 0])


def natural_frequencies(body: Body, coeffs: HydroCoefficients, g: float = GRAVITY) -> dict:
    """Undamped natural frequencies (rad/s) on the coefficient grid: heave ``w^2 (m + A33(w)) = C33``,
    pitch (roll identical) ``w^2 I(w) = C55`` with the inertia of :func:`_pitch_inertia`."""
    hs = hydrostatics(body, g)
    M = body.mass_matrix()
    A = coeffs.added_mass
    w = coeffs.omega
    heave = _natural_frequency(w, M[2, 2] + A[:, 2, 2], hs.c33)
    pitch = _natural_frequency(w, _pitch_inertia(M, A), hs.c55)
    return {"heave": heave, "roll": pitch, "pitch": pitch}


def viscous_damping_matrix(body: Body, coeffs: HydroCoefficients, g: float = GRAVITY) -> np.ndarray:
    """Diagonal 6x6 linear viscous damping from ``body.viscous_damping`` (module docstring).

    Heave/roll/pitch: ``B_v = 2 zeta sqrt(I_eff C)`` with the inertia at the natural frequency;
    surge/sway/yaw: ``B_v = nu (M + A)`` with the added mass at the heave natural frequency. Heave,
    roll and pitch act on the absolute velocity (their stiffness, not the damping, sets the
    long-wave response) and yaw on the absolute rate (the incident flow has no yaw rate)."""
    hs = hydrostatics(body, g)
    M = body.mass_matrix()
    wn = natural_frequencies(body, coeffs, g)
    w = coeffs.omega

    def at(freq, y):
        f = freq if np.isfinite(freq) else float(np.median(w))
        return float(np.interp(f, w, y))

    A = coeffs.added_mass
    zeta = body.viscous_damping
    bv = np.zeros(6)
    a11 = at(wn["heave"], A[:, 0, 0])
    bv[0] = zeta[0] * (M[0, 0] + a11)
    bv[1] = zeta[1] * (M[1, 1] + a11)
    bv[2] = 2 * zeta[2] * math.sqrt((M[2, 2] + at(wn["heave"], A[:, 2, 2])) * hs.c33)
    i_eff = at(wn["pitch"], _pitch_inertia(M, A))
    bv[3] = 2 * zeta[3] * math.sqrt(i_eff * hs.c44)
    bv[4] = 2 * zeta[4] * math.sqrt(i_eff * hs.c55)
    bv[5] = zeta[5] * M[5, 5]
    return np.diag(bv)


def mean_particle_velocity(body: Body, omega, g: float = GRAVITY) -> np.ndarray:
    """Horizontal incident-wave particle velocity averaged over the immersed volume ``V`` (n,), complex,
    per metre of wave amplitude, waves toward +x (``u(t) = Re{U e^{i w t}}``, elevation
    ``eta = Re{e^{i(w t - k x)}}``, so the deep-water particle velocity is ``w e^{kz} e^{-ikx}``):

        U(w) = (w / V) int e^{kz} S(z) dz,   S(z) = int e^{-ikx} dA   (module docstring).

    ``i w rho V U`` is the Froude-Krylov surge force (displaced mass times mean particle
    acceleration). In long waves ``U -> w``: the particles' displacement ``U / (i w) -> -i``, one
    wave amplitude a quarter period behind the elevation.
    """
    w = _check_omega(omega)
    draft = body.equilibrium_draft
    zk, wq, ri, ro = body.nodes(0.0, draft)
    k = (w**2 / g)[:, None]
    volume = np.sum(wq * np.pi * (ro**2 - ri**2))
    return w * np.sum(wq * np.exp(k * (zk - draft)) * _section_s(k, ri, ro), axis=1) / volume


def viscous_excitation(body: Body, omega, bv: np.ndarray, g: float = GRAVITY) -> np.ndarray:
    """The fluid part of the relative-velocity viscous damping, ``(n, 6)`` complex, heading 0:

        F_v = -B_v (i w xi - U e_1)  =>  X_v = B_v11 U e_1

    (``U`` from :func:`mean_particle_velocity`; only surge, since waves of heading 0 move the water
    along x, and sway follows by the rotation of :func:`ship_gym.buoy.analysis.directional_raos`
    with ``B_v22 = B_v11``). Added to ``X`` it makes the long-wave surge equation
    ``[-w^2 (m + A11) + i w B_v11] xi_1 = i w^2 (m + A11) + B_v11 w``, i.e. ``xi_1 = -i``.
    """
    w = _check_omega(omega)
    out = np.zeros((len(w), 6), dtype=complex)
    out[:, 0] = np.asarray(bv)[0, 0] * mean_particle_velocity(body, w, g)
    return out
