"""Axisymmetric buoy hulls and their mass properties.

A hull is a stack of solids of revolution about the vertical axis (:class:`Cylinder`,
:class:`Frustum`, :class:`Toroid`), each placed by the height of its bottom above the keel
(``z = 0`` at the keel, z up, in this *hull frame*). The parts must not overlap in space; every
integral over the hull is then the sum of the parts' integrals. At each height ``z`` a part's
horizontal section is one annulus ``r_i(z) <= r <= r_o(z)`` (``r_i = 0`` for a solid), so that
with ``A(z) = pi (r_o^2 - r_i^2)`` and ``J(z) = pi/2 (r_o^4 - r_i^4)`` (polar second moment):

* volume below height ``h``:          ``V(h) = int_0^h A dz``
* centre of buoyancy:                 ``z_B = (1/V) int_0^T z A dz``  (draft ``T``)
* waterplane area and inertia:        ``A_wp = A(T)``, ``I_wp = J(T) / 2``

The integrals use Gauss-Legendre quadrature per part (exact for cylinders and frusta; for a toroid
in the angle ``u = a sin(t)`` of its tube, where the integrand is smooth).

Mass: a :class:`Body` either has a ``mass`` (its draft follows from ``rho V(T) = mass``) or a
``draft`` (it is *ballasted to the displaced mass*, ``mass = rho V(T)``), a centre of gravity
``kg`` above the keel and radii of gyration about the CG; any of these left out is that of the
hull as a homogeneous solid of the same total mass (for a spar this usually fails the stability
check: give the ballasted ``kg``).

Presets (:data:`PRESETS`) for the seed's three buoys; the seed gives only their sizes, the
dimensions below are this package's assumptions:

==============  ==============================================================================
``spar-10m``    cylinder 10 m long, 1.0 m diameter, draft 8.5 m, KG 3.0 m, pitch/roll radius of
                gyration 2.9 m, yaw 0.35 m (ballast low in the hull)
``spar-27m``    cylinder 27 m long, 1.5 m diameter, draft 24 m, KG 8.0 m, pitch/roll radius of
                gyration 7.8 m, yaw 0.53 m
``toroid-2m``   torus of 2.0 m outer diameter (centre-line radius 0.7 m, tube radius 0.3 m),
                draft 0.35 m (tube centre 5 cm below the waterline), KG 0.25 m, pitch/roll radius
                of gyration 0.6 m, yaw 0.75 m
==============  ==============================================================================
"""

from __future__ import annotations

import json
import math
import numbers
import os
from dataclasses import asdict, dataclass
from functools import cached_property

import numpy as np

from ship_gym.errors import UserInputError

RHO_SEAWATER = 1025.0
"""Sea-water density used throughout, kg/m^3."""

_NQ = 24  # Gauss-Legendre nodes per part

LENGTH_RANGE = (1e-3, 1e3)
"""Allowed lengths (m) of every size, draft, KG and radius of gyration: 1 mm to 1 km keeps every
integral and matrix finite (a 1e-300 m radius divides by zero, a 1e200 m gyradius overflows)."""
RHO_RANGE = (800.0, 1300.0)
"""Allowed water density, kg/m^3 (any natural water, with margin)."""
VISCOUS_DAMPING_MAX = 10.0
"""Largest viscous damping entry (fraction of critical, or decay rate in 1/s)."""


def _number(name: str, value) -> float:
    """``value`` as a finite float, or a ValueError naming ``name``. Refuses bools (TOML/JSON
    ``true`` would otherwise read as 1.0, since ``bool`` is an ``int``), strings and other
    non-numbers (``float("2")`` would accept a quoted number), NaN and infinities."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise UserInputError(f"{name} must be a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise UserInputError(f"{name} must be finite, got {value!r}")
    return v


def _length(name: str, value, allow_zero: bool = False) -> float:
    """A length (m): a positive number (or 0 with ``allow_zero``) no larger than 1 km and, unless
    zero, no smaller than 1 mm (:data:`LENGTH_RANGE`)."""
    v = _number(name, value)
    lo, hi = LENGTH_RANGE
    if v < 0 or (v == 0 and not allow_zero):
        raise UserInputError(f"{name} must be {'>= 0' if allow_zero else 'positive'}, got {value!r}")
    if v > hi or (0 < v < lo and not allow_zero):
        raise UserInputError(f"{name} must lie in [{lo:g}, {hi:g}] m, got {value!r}")
    return v


def _gauss(lo: float, hi: float, n: int = _NQ) -> tuple[np.ndarray, np.ndarray]:
    x, w = np.polynomial.legendre.leggauss(n)
    return 0.5 * (hi - lo) * x + 0.5 * (hi + lo), 0.5 * (hi - lo) * w


def _check_bottom(bottom) -> None:
    _length("part bottom (height above the keel)", bottom, allow_zero=True)


class _Part:
    """What every hull part has: a ``bottom`` above the keel and a ``height``."""

    @property
    def top(self) -> float:
        return self.bottom + self.height


class _Straight(_Part):
    """A part with straight sides: a solid section of outer radius ``_radius_at(z)``."""

    def section(self, z):
        """``(r_i, r_o)`` of the section at heights ``z`` (zero width outside the part)."""
        z = np.asarray(z, dtype=float)
        inside = (z >= self.bottom) & (z <= self.top)
        return np.zeros_like(z), np.where(inside, self._radius_at(z), 0.0)

    def nodes(self, lo: float, hi: float):
        """Quadrature ``(z, w, r_i, r_o)`` for ``int f dz`` over the part between heights lo and hi."""
        a, b = max(lo, self.bottom), min(hi, self.top)
        if b <= a:
            return (np.empty(0),) * 4
        z, w = _gauss(a, b)
        return z, w, *self.section(z)


@dataclass(frozen=True)
class Cylinder(_Straight):
    """Solid vertical cylinder of ``radius`` and ``height`` whose bottom is ``bottom`` above the keel."""

    radius: float
    height: float
    bottom: float = 0.0

    def __post_init__(self):
        _length("cylinder radius", self.radius)
        _length("cylinder height", self.height)
        _check_bottom(self.bottom)

    @property
    def max_radius(self) -> float:
        return self.radius

    def _radius_at(self, z):
        return self.radius

    def profile(self, top: float, h: float) -> np.ndarray:
        """Meridian ``(r, z)`` points of the outer surface from the axis at the bottom up to ``top``."""
        zt = min(top, self.top)
        nr = max(2, math.ceil(self.radius / h))
        nz = max(2, math.ceil((zt - self.bottom) / h))
        r = np.linspace(0.0, self.radius, nr + 1)
        z = np.linspace(self.bottom, zt, nz + 1)[1:]
        return np.r_[np.c_[r, np.full_like(r, self.bottom)], np.c_[np.full_like(z, self.radius), z]]


@dataclass(frozen=True)
class Frustum(_Straight):
    """Solid cone frustum: radius ``radius_bottom`` at its bottom, ``radius_top`` at its top."""

    radius_bottom: float
    radius_top: float
    height: float
    bottom: float = 0.0

    def __post_init__(self):
        for name, v in (("frustum bottom radius", self.radius_bottom), ("frustum top radius", self.radius_top)):
            _length(name, v, allow_zero=True)  # a cone's tip may be 0
        if max(self.radius_bottom, self.radius_top) < LENGTH_RANGE[0]:
            raise UserInputError(f"a frustum needs a radius of at least {LENGTH_RANGE[0]:g} m at one end")
        _length("frustum height", self.height)
        _check_bottom(self.bottom)

    @property
    def max_radius(self) -> float:
        return max(self.radius_bottom, self.radius_top)

    def radius(self, z):
        s = (np.asarray(z, dtype=float) - self.bottom) / self.height
        return self.radius_bottom + (self.radius_top - self.radius_bottom) * s

    _radius_at = radius

    def profile(self, top: float, h: float) -> np.ndarray:
        zt = min(top, self.top)
        rb, rt = self.radius_bottom, float(self.radius(zt))
        nr = max(2, math.ceil(rb / h)) if rb > 0 else 0
        slant = math.hypot(rt - rb, zt - self.bottom)
        ns = max(2, math.ceil(slant / h))
        pts = [] if nr == 0 else [np.c_[np.linspace(0.0, rb, nr + 1), np.full(nr + 1, self.bottom)]]
        s = np.linspace(0.0, 1.0, ns + 1)[(1 if nr else 0):]
        pts.append(np.c_[rb + (rt - rb) * s, self.bottom + (zt - self.bottom) * s])
        return np.concatenate(pts)


@dataclass(frozen=True)
class Toroid(_Part):
    """Solid torus: centre-line radius ``major_radius``, tube radius ``tube_radius``, bottom above keel.

    Its tube centre lies at ``bottom + tube_radius``; at height ``u`` from the tube centre the section
    is the annulus ``R -+ sqrt(a^2 - u^2)``, so ``A = 4 pi R sqrt(a^2 - u^2)``.
    """

    major_radius: float
    tube_radius: float
    bottom: float = 0.0

    def __post_init__(self):
        _length("toroid major radius", self.major_radius)
        _length("toroid tube radius", self.tube_radius)
        if self.tube_radius > self.major_radius:
            raise UserInputError(
                f"toroid tube radius {self.tube_radius} exceeds its major radius {self.major_radius} (self-intersecting)"
            )
        _check_bottom(self.bottom)

    @property
    def height(self) -> float:
        return 2 * self.tube_radius

    @property
    def centre(self) -> float:
        return self.bottom + self.tube_radius

    @property
    def max_radius(self) -> float:
        return self.major_radius + self.tube_radius

    def section(self, z):
        u = np.asarray(z, dtype=float) - self.centre
        half = np.sqrt(np.clip(self.tube_radius**2 - u**2, 0.0, None))
        inside = np.abs(u) <= self.tube_radius
        return np.where(inside, self.major_radius - half, 0.0), np.where(inside, self.major_radius + half, 0.0)

    def nodes(self, lo: float, hi: float):
        a = self.tube_radius
        t_lo = math.asin(np.clip((lo - self.centre) / a, -1, 1))
        t_hi = math.asin(np.clip((hi - self.centre) / a, -1, 1))
        if t_hi <= t_lo:
            return (np.empty(0),) * 4
        t, wt = _gauss(t_lo, t_hi, 2 * _NQ)
        z = self.centre + a * np.sin(t)
        ri, ro = self.section(z)
        return z, wt * a * np.cos(t), ri, ro

    def profile(self, top: float, h: float) -> np.ndarray:
        """Tube meridian below ``top``: from the inner point at ``top`` down and round to the outer one."""
        a, R = self.tube_radius, self.major_radius
        t_top = math.asin(np.clip((top - self.centre) / a, -1, 1))
        # angle phi measured on the tube circle: point = (R + a cos phi, centre + a sin phi)
        phi0, phi1 = math.pi - t_top, 2 * math.pi + t_top  # inner waterline -> bottom -> outer waterline
        n = max(8, math.ceil(a * (phi1 - phi0) / h))
        phi = np.linspace(phi0, phi1, n + 1)
        return np.c_[R + a * np.cos(phi), self.centre + a * np.sin(phi)]


Part = Cylinder | Frustum | Toroid


def spar(length: float, diameter: float, bottom: float = 0.0) -> Cylinder:
    """A spar: a slender vertical cylinder."""
    return Cylinder(radius=_length("spar diameter", diameter) / 2, height=length, bottom=bottom)


def discus(diameter: float, height: float, bottom: float = 0.0) -> Cylinder:
    """A discus hull: a flat vertical cylinder (diameter several times its height)."""
    return Cylinder(radius=_length("discus diameter", diameter) / 2, height=height, bottom=bottom)


DOF_NAMES = ("surge", "sway", "heave", "roll", "pitch", "yaw")

DEFAULT_VISCOUS_DAMPING = (0.05, 0.05, 0.05, 0.05, 0.05, 0.05)
"""Linear viscous damping per DOF. Heave, roll, pitch: fraction of critical,
``B_v = 2 zeta sqrt((M + A(w_n)) C)``; surge, sway, yaw (no stiffness): a decay rate in 1/s,
``B_v = nu (M + A)``, surge and sway acting on the velocity relative to the water
(:func:`ship_gym.buoy.hydrodynamics.viscous_excitation`)."""


@dataclass(frozen=True)
class Body:
    """A free-floating axisymmetric buoy: hull parts plus mass model.

    Give exactly one of ``mass`` (kg) and ``draft`` (m; the body is then ballasted to its displaced
    mass). ``kg`` is the height of the CG above the keel; ``gyradius_pitch`` (= roll) and
    ``gyradius_yaw`` the radii of gyration about the CG, so ``I44 = I55 = m r_p^2``, ``I66 = m r_y^2``.
    """

    parts: tuple
    mass: float | None = None
    draft: float | None = None
    kg: float | None = None
    gyradius_pitch: float | None = None
    gyradius_yaw: float | None = None
    viscous_damping: tuple = DEFAULT_VISCOUS_DAMPING
    rho: float = RHO_SEAWATER
    name: str = "buoy"

    def __post_init__(self):
        object.__setattr__(self, "parts", (self.parts,) if isinstance(self.parts, _Part) else tuple(self.parts))
        if not self.parts:
            raise UserInputError("a body needs at least one part")
        for p in self.parts:
            if not isinstance(p, _Part):
                raise UserInputError(f"unknown hull part {p!r}")
        if min(p.bottom for p in self.parts) != 0.0:
            raise UserInputError("the lowest part must start at the keel (bottom = 0)")
        rho = _number("water density rho", self.rho)
        if not RHO_RANGE[0] <= rho <= RHO_RANGE[1]:
            raise UserInputError(f"water density rho must lie in [{RHO_RANGE[0]:g}, {RHO_RANGE[1]:g}] kg/m^3, "
                                 f"got {self.rho!r}")
        if (self.mass is None) == (self.draft is None):
            raise UserInputError("give exactly one of mass and draft")
        if self.mass is not None:
            if not _number("mass", self.mass) > 0:
                raise UserInputError(f"mass must be positive and finite, got {self.mass!r}")
            if self.mass >= self.rho * self.total_volume:
                raise UserInputError(
                    f"body does not float: mass {self.mass:.6g} kg >= displaced mass when fully submerged "
                    f"{self.rho * self.total_volume:.6g} kg"
                )
            if self.equilibrium_draft < LENGTH_RANGE[0]:  # the draft the mass gives, held to the draft's range
                raise UserInputError(
                    f"mass {self.mass:.6g} kg floats the body at a draft of {self.equilibrium_draft:.3g} m, "
                    f"below {LENGTH_RANGE[0]:g} m"
                )
        else:
            _length("draft", self.draft)
            if self.draft >= self.height:
                raise UserInputError(f"draft {self.draft} m is not below the top of the hull ({self.height} m): "
                                     "body would sink")
        for name in ("kg", "gyradius_pitch", "gyradius_yaw"):
            v = getattr(self, name)
            if v is not None:
                _length(name, v)
        vd = self.viscous_damping
        if isinstance(vd, (str, bytes)) or not hasattr(vd, "__len__") or len(vd) != 6:
            raise UserInputError(f"viscous_damping must be 6 non-negative numbers, got {vd!r}")
        vd = tuple(_number(f"viscous_damping[{DOF_NAMES[i]}]", v) for i, v in enumerate(vd))
        if not all(0 <= v <= VISCOUS_DAMPING_MAX for v in vd):
            raise UserInputError(f"viscous_damping entries must lie in [0, {VISCOUS_DAMPING_MAX:g}], "
                                 f"got {self.viscous_damping!r}")
        object.__setattr__(self, "viscous_damping", vd)

    # --- hull integrals -------------------------------------------------------------------------
    @property
    def height(self) -> float:
        return max(p.top for p in self.parts)

    @property
    def max_radius(self) -> float:
        return max(p.max_radius for p in self.parts)

    def nodes(self, lo: float = 0.0, hi: float = math.inf):
        """Concatenated quadrature ``(z, w, r_i, r_o)`` of all parts between heights lo and hi."""
        out = [p.nodes(lo, min(hi, p.top)) for p in self.parts]
        return tuple(np.concatenate([o[i] for o in out]) for i in range(4))

    def part_sections(self, z) -> list:
        """Each part's annulus ``(r_i, r_o)`` at heights ``z``; at a joint (a part's top on another
        part's bottom) only the upper part's, so that a section there, such as a waterline on the
        joint, is counted once and not twice."""
        z = np.asarray(z, dtype=float)
        bottoms = {p.bottom for p in self.parts}
        out = []
        for p in self.parts:
            ri, ro = p.section(z)
            if p.top in bottoms:
                ro = np.where(z == p.top, ri, ro)
            out.append((ri, ro))
        return out

    def section(self, z):
        """Total area ``A(z)`` and polar moment ``J(z)`` of the horizontal sections at heights z
        (:meth:`part_sections`: at a joint, the upper part's)."""
        z = np.asarray(z, dtype=float)
        area = np.zeros_like(z)
        polar = np.zeros_like(z)
        for ri, ro in self.part_sections(z):
            area += np.pi * (ro**2 - ri**2)
            polar += 0.5 * np.pi * (ro**4 - ri**4)
        return area, polar

    def volume_below(self, h: float) -> float:
        z, w, ri, ro = self.nodes(0.0, h)
        return float(np.sum(w * np.pi * (ro**2 - ri**2)))

    @cached_property
    def total_volume(self) -> float:
        return self.volume_below(self.height)

    # --- mass model -----------------------------------------------------------------------------
    @cached_property
    def equilibrium_draft(self) -> float:
        """Draft T with ``rho V(T) = mass`` (or the given draft)."""
        if self.draft is not None:
            return float(self.draft)
        target = self.mass / self.rho
        from scipy.optimize import brentq  # deferred: scipy.optimize is slow to import, and most uses never solve

        return float(brentq(lambda h: self.volume_below(h) - target, 0.0, self.height, xtol=1e-12, rtol=1e-14))

    @cached_property
    def displaced_mass(self) -> float:
        return self.rho * self.volume_below(self.equilibrium_draft)

    @cached_property
    def solid(self) -> dict:
        """Homogeneous-solid properties of the whole hull: volume, centroid, radii of gyration about it."""
        z, w, ri, ro = self.nodes(0.0, self.height)
        a = np.pi * (ro**2 - ri**2)
        jp = 0.5 * np.pi * (ro**4 - ri**4)
        vol = np.sum(w * a)
        zc = np.sum(w * a * z) / vol
        # I_xx per unit density: int (y^2 + (z - zc)^2) dV = int (J/2 + A (z - zc)^2) dz
        ixx = np.sum(w * (0.5 * jp + a * (z - zc) ** 2))
        izz = np.sum(w * jp)
        return {"volume": float(vol), "zc": float(zc), "r_pitch": float(np.sqrt(ixx / vol)), "r_yaw": float(np.sqrt(izz / vol))}

    @property
    def total_mass(self) -> float:
        return float(self.mass) if self.mass is not None else self.displaced_mass

    @property
    def kg_value(self) -> float:
        return float(self.kg) if self.kg is not None else self.solid["zc"]

    @property
    def r_pitch(self) -> float:
        return float(self.gyradius_pitch) if self.gyradius_pitch is not None else self.solid["r_pitch"]

    @property
    def r_yaw(self) -> float:
        return float(self.gyradius_yaw) if self.gyradius_yaw is not None else self.solid["r_yaw"]

    def mass_matrix(self) -> np.ndarray:
        """6x6 rigid-body mass matrix about the CG: ``diag(m, m, m, m r_p^2, m r_p^2, m r_y^2)``."""
        m = self.total_mass
        return np.diag([m, m, m, m * self.r_pitch**2, m * self.r_pitch**2, m * self.r_yaw**2])

    def to_dict(self) -> dict:
        """The body as the mapping :func:`body_from_dict` reads (each part by its ``shape``)."""
        return {
            "name": self.name,
            "parts": [{"shape": type(p).__name__.lower(), **asdict(p)} for p in self.parts],
            **{k: getattr(self, k) for k in MASS_PROPERTIES},
            "viscous_damping": list(self.viscous_damping),
            "rho": self.rho,
        }


PRESETS = {
    "spar-10m": dict(parts=(spar(10.0, 1.0),), draft=8.5, kg=3.0, gyradius_pitch=2.9, gyradius_yaw=0.35),
    "spar-27m": dict(parts=(spar(27.0, 1.5),), draft=24.0, kg=8.0, gyradius_pitch=7.8, gyradius_yaw=0.53),
    "toroid-2m": dict(parts=(Toroid(0.7, 0.3),), draft=0.35, kg=0.25, gyradius_pitch=0.6, gyradius_yaw=0.75),
}
"""The seed's three buoys with this package's assumed dimensions (see the module docstring)."""


def preset(name: str, **overrides) -> Body:
    """The named preset body (``spar-10m``, ``spar-27m``, ``toroid-2m``), optionally with overrides."""
    if name not in PRESETS:
        raise UserInputError(f"unknown buoy preset {name!r}; choose one of {sorted(PRESETS)}")
    return Body(**{**PRESETS[name], "name": name, **overrides})


_SHAPES = {
    "cylinder": (Cylinder, ("radius", "height", "bottom")),
    "spar": (spar, ("length", "diameter", "bottom")),
    "discus": (discus, ("diameter", "height", "bottom")),
    "frustum": (Frustum, ("radius_bottom", "radius_top", "height", "bottom")),
    "toroid": (Toroid, ("major_radius", "tube_radius", "bottom")),
}
"""Each shape of a body file: its constructor and numeric fields, the constructor's arguments in
order (checked by name before the part is built: ``spar``'s ``diameter`` becomes a radius, so the
part itself could not name it)."""
MASS_PROPERTIES = ("mass", "draft", "kg", "gyradius_pitch", "gyradius_yaw")
_MAY_BE_ZERO = ("bottom", "radius_bottom", "radius_top")


def body_from_dict(spec: dict) -> Body:
    """Build a body from a mapping (the TOML/JSON layout of :func:`load_body`).

    Parts without ``bottom`` are stacked on top of the previous part.
    """
    if not isinstance(spec, dict):
        raise UserInputError("a body description must be a table/object")
    raw_parts = spec.get("parts")
    if not raw_parts:
        raise UserInputError("body description has no 'parts'")
    if not isinstance(raw_parts, (list, tuple)):
        raise UserInputError(f"body description 'parts' must be a list of tables, got {raw_parts!r}")
    parts, top = [], 0.0
    for i, d in enumerate(raw_parts):
        if not isinstance(d, dict):
            raise UserInputError(f"part {i} must be a table/object, got {d!r}")
        d = dict(d)
        shape = str(d.pop("shape", "")).lower()
        if shape not in _SHAPES:
            raise UserInputError(f"part {i}: unknown shape {shape!r}; choose one of {sorted(_SHAPES)}")
        d.setdefault("bottom", top)
        make, keys = _SHAPES[shape]
        for key in keys:  # all lengths; a bottom and a cone's tip radius may be 0
            if key in d:
                d[key] = _length(f"part {i} ({shape}) field {key!r}", d[key], allow_zero=key in _MAY_BE_ZERO)
        missing = [key for key in keys if key not in d]
        if missing:
            raise UserInputError(f"part {i} ({shape}): missing field {missing[0]!r}")
        part = make(*(d[key] for key in keys))
        parts.append(part)
        top = part.top
    # mass properties either in a [mass] table or at the top level
    mass_spec = dict(spec["mass"]) if isinstance(spec.get("mass"), dict) else {}
    for k in MASS_PROPERTIES:
        if k in spec and k not in mass_spec and not isinstance(spec[k], dict):
            mass_spec[k] = spec[k]
    mass_spec = {k: v if v is None else _number(f"mass property {k!r}", v) for k, v in mass_spec.items()}
    kw = {k: mass_spec.get(k) for k in MASS_PROPERTIES}
    damping = spec.get("viscous_damping", spec.get("damping"))
    if isinstance(damping, dict):
        damping = [damping.get(n, DEFAULT_VISCOUS_DAMPING[i]) for i, n in enumerate(DOF_NAMES)]
    if damping is not None:
        if not isinstance(damping, (list, tuple)):
            raise UserInputError(f"viscous_damping must be a list of 6 numbers or a table by DOF name, got {damping!r}")
        kw["viscous_damping"] = tuple(damping)  # each entry checked by Body, named by its DOF
    if "rho" in spec:
        kw["rho"] = _number("rho", spec["rho"])
    return Body(parts=tuple(parts), name=str(spec.get("name", "buoy")), **kw)


def load_body(path: str | os.PathLike) -> Body:
    """Load a body from a TOML (``.toml``) or JSON file.

    Example (TOML)::

        name = "discus-3m"
        [[parts]]
        shape = "discus"      # cylinder(radius, height) | spar(length, diameter) |
        diameter = 3.0        # discus(diameter, height) | frustum(radius_bottom, radius_top, height)
        height = 1.2          # | toroid(major_radius, tube_radius); optional bottom (m above keel)
        [mass]
        draft = 0.6           # or mass = ... (kg)
        kg = 0.4
        gyradius_pitch = 0.9
        gyradius_yaw = 1.0
        [damping]             # optional, see DEFAULT_VISCOUS_DAMPING
        heave = 0.05

    Every numeric field must be a number (``true``, ``"1.2"``, NaN and infinities are refused with
    a ValueError naming the field), lengths within :data:`LENGTH_RANGE`, ``rho`` within
    :data:`RHO_RANGE`, damping entries within ``[0, VISCOUS_DAMPING_MAX]``.
    """
    path = os.fspath(path)
    try:
        with open(path, "rb") as fh:
            raw = fh.read()
    except OSError as exc:
        raise UserInputError(f"cannot read body file {path!r}: {exc.strerror}") from None
    try:
        if path.lower().endswith(".toml"):
            import tomllib

            spec = tomllib.loads(raw.decode("utf-8"))
        else:
            spec = json.loads(raw.decode("utf-8"))
    except Exception as exc:  # noqa: BLE001 - any parse error is a bad file
        raise UserInputError(f"cannot parse body file {path!r}: {exc}") from None
    return body_from_dict(spec)
