"""Six-degree-of-freedom design and analysis of free-floating axisymmetric buoys.

The program of the second seed paper (OSDC, after the WHOI heave/roll work): geometry and mass
(:mod:`.geometry`), hydrostatics (:mod:`.hydrostatics`), hydrodynamic coefficients from closed-form
approximations or the Capytaine BEM solver (:mod:`.hydrodynamics`), frequency-domain RAOs, response
spectra and probable amplitudes (:mod:`.analysis`), time-domain motion and a strap-down IMU
(:mod:`.timedomain`) and the ``BuoyEstimate-v0`` / ``BuoyPredict-v0`` environments (:mod:`.envs`).

Coordinates: x along the mean wave direction of heading 0, z up, origin on the axis in the mean
free surface; DOFs ordered surge, sway, heave, roll, pitch, yaw (m, rad); rotations right-handed
about the centre of gravity.
"""

from .geometry import PRESETS, Body, Cylinder, Frustum, Toroid, discus, load_body, preset, spar
from .hydrostatics import Hydrostatics, hydrostatics

_ANALYSIS = ("BuoyAnalysis", "analyze", "probable_amplitudes")


def __getattr__(name: str):
    # the analysis pulls in scipy: imported when first used, so that registering the ids stays light
    if name in _ANALYSIS:
        from . import analysis

        return getattr(analysis, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "PRESETS",
    "Body",
    "Cylinder",
    "Frustum",
    "Toroid",
    "discus",
    "spar",
    "preset",
    "load_body",
    "Hydrostatics",
    "hydrostatics",
    "BuoyAnalysis",
    "analyze",
    "probable_amplitudes",
]
