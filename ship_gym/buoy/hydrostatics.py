"""Hydrostatics of a free-floating axisymmetric body.

With draft ``T`` (keel depth), displaced volume ``V = int_0^T A dz``, waterplane area
``A_wp = A(T)`` and waterplane second moment ``I_wp = J(T)/2`` (about a diameter), heights above
the keel:

* ``KB = (1/V) int_0^T z A(z) dz``           centre of buoyancy
* ``BM = I_wp / V``                           metacentric radius (``R^2 / (4 T)`` for a cylinder)
* ``GM = KB + BM - KG``                       metacentric height; ``GM <= 0`` is unstable
* ``C33 = rho g A_wp``, ``C44 = C55 = rho g V GM``  (free floating: no surge, sway, yaw stiffness)

and the natural periods ``T_n = 2 pi sqrt((M + A(w_n)) / C)`` of heave and of roll/pitch (the
latter with the surge coupling eliminated, see :func:`ship_gym.buoy.hydrodynamics.natural_frequencies`).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from ..waves import GRAVITY
from .geometry import Body

from ship_gym.errors import UserInputError


@dataclass(frozen=True)
class Hydrostatics:
    """Hydrostatic properties (SI units; heights above the keel, stiffness about the CG)."""

    mass: float
    volume: float
    draft: float
    freeboard: float
    waterplane_area: float
    waterplane_inertia: float
    kb: float
    bm: float
    kg: float
    gm: float
    c33: float
    c44: float
    c55: float

    @property
    def stiffness(self) -> np.ndarray:
        """6x6 hydrostatic stiffness matrix (only heave, roll, pitch are non-zero)."""
        return np.diag([0.0, 0.0, self.c33, self.c44, self.c55, 0.0])

    def to_dict(self) -> dict:
        return asdict(self)


def hydrostatics(body: Body, g: float = GRAVITY, check_stability: bool = True) -> Hydrostatics:
    """Hydrostatics of ``body`` at its equilibrium draft.

    Raises ``ValueError`` when the body is unstable (``GM <= 0``) unless ``check_stability`` is False.
    """
    draft = body.equilibrium_draft
    z, w, ri, ro = body.nodes(0.0, draft)
    area = np.pi * (ro**2 - ri**2)
    volume = float(np.sum(w * area))
    kb = float(np.sum(w * area * z) / volume)
    a_wp, j_wp = body.section(np.array([draft]))
    a_wp, i_wp = float(a_wp[0]), float(j_wp[0]) / 2
    if a_wp <= 0:
        raise UserInputError("the body has no waterplane at its equilibrium draft")
    bm = i_wp / volume
    kg = body.kg_value
    gm = kb + bm - kg
    if check_stability and gm <= 0:
        raise UserInputError(
            f"body {body.name!r} is unstable: GM = KB + BM - KG = {kb:.4g} + {bm:.4g} - {kg:.4g} = {gm:.4g} m <= 0"
        )
    rho = body.rho
    return Hydrostatics(
        mass=body.total_mass,
        volume=volume,
        draft=draft,
        freeboard=body.height - draft,
        waterplane_area=a_wp,
        waterplane_inertia=i_wp,
        kb=kb,
        bm=bm,
        kg=kg,
        gm=gm,
        c33=rho * g * a_wp,
        c44=rho * g * volume * gm,
        c55=rho * g * volume * gm,
    )
