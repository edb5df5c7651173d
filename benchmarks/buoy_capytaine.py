"""The buoy's closed-form coefficients against Capytaine: natural periods, mesh convergence, the closed form's domain.

    python benchmarks/buoy_capytaine.py [--page FILE]

Needs the ``bem`` extra (``pip install 'ship-gym[bem]'``); Capytaine's results are cached under
``$SHIP_GYM_CACHE/capytaine`` (default ``~/.cache/ship-gym/capytaine``), so a second run reads them.

* Natural periods (:func:`natural_period_rows`): the heave and the roll-pitch natural periods,
  closed form / Capytaine (same body), of the two test bodies of ``tests/test_buoy_capytaine.py``
  on its coarse mesh and of the three presets on the default mesh. Each is the root of ``w^2 (m +
  A33(w)) = C33`` (and of its pitch analogue) by linear interpolation on 31 frequencies over +-3 %
  of the closed form's root; where Capytaine's root lies outside that band it is found on +-30 %
  first, then refined on +-3 % around it. For the test bodies also the largest difference of the
  two sources' heave RAOs on the tests' 8-point grid, against the peak.
* Mesh (:func:`mesh_rows`): the test cylinder's Capytaine heave period on three meshes.
* Domain (:func:`domain_rows`): the hulls inside and outside the closed form's domain, each with
  the closed form's heave natural period error ``T_closed / T_bem - 1`` and its largest ``A33``
  error ``|A33_closed / A33_bem - 1|`` over 11 frequencies (:func:`heave_against_capytaine`).

``--page FILE`` also writes the tables as a page, and their numbers as JSON beside it.
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from harness import add_page_option, check_page_option, page_header, page_meta, write_page
from ship_gym.buoy.analysis import solve_raos
from ship_gym.buoy.geometry import PRESETS, Body, Cylinder, Frustum, preset
from ship_gym.buoy.hydrodynamics import (capytaine_coefficients, closed_form, closed_form_domain,
                                         closed_form_max_frequency, natural_frequencies, viscous_damping_matrix)
from ship_gym.threads import as_ship_gym_process

TEST_BODIES = {
    "cylinder": (Body(parts=(Cylinder(1.0, 3.0),), draft=2.0, kg=0.8, gyradius_pitch=0.8, gyradius_yaw=0.7,
                      name="cyl"), {"panel_size": 0.25, "n_theta": 16}),
    "spar": (Body(parts=(Cylinder(0.5, 11.0),), draft=10.0, kg=3.0, gyradius_pitch=3.0, gyradius_yaw=0.35,
                  name="spar"), {"panel_size": 0.4, "n_theta": 16}),
}
"""The test bodies of the Capytaine tests and their coarse meshes: cylinder R 1 m, draft 2 m; spar
R 0.5 m, draft 10 m."""
TEST_LABELS = {"cylinder": "cylinder R 1 m, draft 2 m (test mesh)", "spar": "spar R 0.5 m, draft 10 m (test mesh)"}
MESHES = (("test mesh, panel 0.25 m, 16 sectors", {"panel_size": 0.25, "n_theta": 16}),
          ("default mesh", {}),
          ("panel 0.1 m, 32 sectors", {"panel_size": 0.1, "n_theta": 32}))


def _walled(deg, radius=1.0, draft=2.0):
    """A frustum hull of waterline radius ``radius`` whose wall leans ``deg`` off vertical (> 0: narrower at the keel)."""
    t = math.tan(math.radians(deg))
    height = 1.5 * draft
    bottom = radius - draft * t
    return Body(parts=(Frustum(bottom, bottom + height * t, height),), draft=draft, kg=0.4 * draft,
                name=f"wall {deg:+g} deg")


def _cylinder(radius, draft):
    return Body(parts=(Cylinder(radius, 1.5 * draft),), draft=draft, kg=0.4 * draft, name=f"cylinder T/R {draft / radius:g}")


BULB = Body(  # 8 m beam, 4.5 m draft, widest at the waterline (a joint), a cone at the keel
    parts=(Frustum(0.0, 2.5, 1.5), Frustum(2.5, 3.5, 1.5, 1.5), Frustum(3.5, 4.0, 1.5, 3.0), Cylinder(4.0, 1.5, 4.5)),
    draft=4.5, kg=2.5, name="bulb",
)
INSIDE = {
    "cylinder T/R 0.5": _cylinder(2.0, 1.0),
    "spar T/R 8": _cylinder(0.5, 4.0),
    "wall +1 deg": _walled(1.0),
    "wall -1 deg": _walled(-1.0),
    "toroid-2m": preset("toroid-2m"),
}
"""Hulls inside the closed form's domain (``closed_form_domain`` is None)."""
OUTSIDE = {
    "wall +10 deg": _walled(10.0),
    "bulb": BULB,
    "wide over narrow": Body(parts=(Cylinder(1.0, 1.0), Cylinder(2.0, 2.0, 1.0)), draft=2.0, kg=0.8, name="step"),
    "heave plate under a spar": Body(parts=(Cylinder(2.0, 0.3), Cylinder(0.7, 5.0, 0.3)), draft=4.0, kg=1.0,
                                     name="plate"),
}
"""Hulls outside it."""
HULL_LABELS = {
    "cylinder T/R 0.5": "cylinder R 2 m, draft 1 m",
    "spar T/R 8": "spar R 0.5 m, draft 4 m",
    "wall +1 deg": "frustum, wall 1 deg off vertical, narrower at the keel (R 1 m at the waterline, draft 2 m)",
    "wall -1 deg": "the same, wider at the keel",
    "toroid-2m": "`toroid-2m`",
    "wall +10 deg": "the same frustum, wall 10 deg off vertical",
    "bulb": "bulb: stacked frusta, 8 m beam, 4.5 m draft, widest at the waterline, a cone at the keel",
    "wide over narrow": "cylinder R 2 m on a cylinder R 1 m, draft 2 m",
    "heave plate under a spar": "heave plate R 2 m under a spar R 0.7 m, draft 4 m",
}


def heave_against_capytaine(body: Body) -> tuple[float, float]:
    """``(period error, A33 error)`` of the closed form against Capytaine (coarse mesh: about 1 s).

    Frequencies: 5 over ``0.1 .. 1 w_max`` (``k R_eq`` up to 2.5) and 6 over ``0.8 .. 1.3`` times
    the closed form's heave natural frequency ``w_n``. The period error is ``T_closed / T_bem - 1``
    (both roots on that grid), the A33 error ``max |A33_closed / A33_bem - 1|`` over it.
    """
    w_max = closed_form_max_frequency(body)
    w_n = natural_frequencies(body, closed_form(body, np.linspace(0.05, w_max, 400)))["heave"]
    grid = np.unique(np.r_[np.linspace(0.1, 1.0, 5) * w_max, np.linspace(0.8, 1.3, 6) * w_n])
    grid = grid[grid <= w_max]
    draft, radius = body.equilibrium_draft, body.max_radius
    bem = capytaine_coefficients(body, grid, panel_size=max(min(draft, radius) / 3, max(draft, radius) / 20), n_theta=10)
    cf = closed_form(body, grid)
    period = natural_frequencies(body, bem)["heave"] / natural_frequencies(body, cf)["heave"] - 1
    return float(period), float(np.max(np.abs(cf.added_mass[:, 2, 2] / bem.added_mass[:, 2, 2] - 1)))


def _root(body: Body, coeffs, dof: str):
    w = natural_frequencies(body, coeffs)[dof]
    return None if w is None or not np.isfinite(w) else float(w)


def fine_period(body: Body, dof: str, mesh: dict | None) -> float:
    """The natural period (s) of ``dof`` (``"heave"`` or ``"pitch"``) on 31 frequencies over +-3 %
    of the closed form's root: the closed form's with ``mesh`` None, else Capytaine's on that mesh
    (on +-30 % first where its root lies outside the band)."""
    w0 = _root(body, closed_form(body, np.linspace(0.05, 8.0, 4000)), dof)
    solve = (lambda w: closed_form(body, w)) if mesh is None else (lambda w: capytaine_coefficients(body, w, **mesh))
    root = _root(body, solve(np.linspace(0.97 * w0, 1.03 * w0, 31)), dof)
    if root is None:
        wide = _root(body, solve(np.linspace(0.7 * w0, 1.3 * w0, 31)), dof)
        if wide is None:
            return float("nan")
        root = _root(body, solve(np.linspace(0.97 * wide, 1.03 * wide, 31)), dof)
    return float("nan") if root is None else 2 * math.pi / root


def heave_rao_difference(body: Body, mesh: dict) -> list[float]:
    """``[max |RAO_closed - RAO_bem|, max RAO_bem]`` of heave on the tests' 8-point grid (0.3 ... 2.8
    rad/s), with the same viscous damping for both sources."""
    grid = np.linspace(0.3, 2.8, 8)
    bem = capytaine_coefficients(body, grid, **mesh)
    bv = viscous_damping_matrix(body, bem)
    r_cf = np.abs(solve_raos(body, closed_form(body, grid), bv)[:, 2])
    r_bem = np.abs(solve_raos(body, bem, bv)[:, 2])
    return [float(np.max(np.abs(r_cf - r_bem))), float(r_bem.max())]


def natural_period_rows() -> list[dict]:
    """Closed form and Capytaine natural periods (s) of the test bodies (test mesh, with their heave
    RAOs' difference) and of the presets (default mesh)."""
    bodies = [(TEST_LABELS[n], b, m, True) for n, (b, m) in TEST_BODIES.items()]
    bodies += [(f"`{name}`", preset(name), {}, False) for name in PRESETS]
    rows = []
    for label, body, mesh, rao in bodies:
        row = {"body": label, "rao": heave_rao_difference(body, mesh) if rao else None}
        for dof in ("heave", "pitch"):
            row[dof] = [fine_period(body, dof, None), fine_period(body, dof, mesh)]
        rows.append(row)
    return rows


def mesh_rows() -> list[dict]:
    body, _ = TEST_BODIES["cylinder"]
    rows = [{"mesh": "closed form", "heave": fine_period(body, "heave", None)}]
    return rows + [{"mesh": label, "heave": fine_period(body, "heave", mesh)} for label, mesh in MESHES]


def domain_rows() -> list[dict]:
    rows = []
    for inside, hulls in ((True, INSIDE), (False, OUTSIDE)):
        for name, body in hulls.items():
            assert (closed_form_domain(body) is None) == inside, name
            period, a33 = heave_against_capytaine(body)
            rows.append({"hull": HULL_LABELS[name], "inside": inside, "period": period, "a33": a33})
    return rows


def _pair(values: list[float]) -> str:
    closed, bem = values
    if not (np.isfinite(closed) and np.isfinite(bem)):
        return "-"
    return f"{closed:.3f} s / {bem:.3f} s ({100 * (closed / bem - 1):+.1f} %)"


def render_page(data: dict) -> str:
    about = ("The buoy's closed-form hydrodynamic coefficients against Capytaine's on the same body with the same "
             "viscous damping (the `bem` extra); the numbers do not depend on the machine.")
    lines = [page_header("Buoy: the closed form against Capytaine", data["meta"], about),
             "## Natural periods", "",
             "Closed form / Capytaine, the root of `w^2 (m + A33(w)) = C33` (and of its pitch analogue) by linear "
             "interpolation on 31 frequencies over +-3 % of the closed form's root (+-30 % first where Capytaine's "
             "lies outside); the percentage is closed form / Capytaine - 1. The test bodies on the tests' coarse "
             "mesh, the presets on the default mesh.", "",
             "| body | heave natural period | roll-pitch natural period | heave RAO (8-point test grid) |",
             "| --- | --- | --- | --- |"]
    lines += [f"| {r['body']} | {_pair(r['heave'])} | {_pair(r['pitch'])} | "
              + ("-" if r["rao"] is None else f"max diff {r['rao'][0]:.3f} at a peak of {r['rao'][1]:.2f}") + " |"
              for r in data["periods"]]
    lines += ["", "## The test cylinder's heave period against the mesh", "", "| mesh | heave natural period |",
              "| --- | ---: |"]
    lines += [f"| {r['mesh']} | {r['heave']:.3f} s |" for r in data["mesh"]]
    lines += ["", "## The closed form's domain", "",
              "Each hull's heave natural period error `T_closed / T_bem - 1` and largest `A33` error "
              "`|A33_closed / A33_bem - 1|` over 11 frequencies (5 over `k R_eq` 0.025..2.5, 6 around the heave "
              "resonance), on a coarse mesh.", "", "| hull | domain | heave natural period | A33 |",
              "| --- | --- | ---: | ---: |"]
    lines += [f"| {r['hull']} | {'inside' if r['inside'] else 'outside'} | {100 * r['period']:+.1f} % | "
              f"{100 * r['a33']:.0f} % |" for r in data["domain"]]
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    as_ship_gym_process()
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_page_option(parser)
    args = parser.parse_args(argv)
    check_page_option(parser, args)
    try:
        import capytaine  # noqa: F401
    except ImportError:
        parser.error("Capytaine is not installed: pip install 'ship-gym[bem]'")
    data = {"meta": page_meta("buoy_capytaine.py", argv), "periods": natural_period_rows(), "mesh": mesh_rows(),
            "domain": domain_rows()}
    text = render_page(data)
    print(text)
    if args.page is not None:
        write_page(args.page, text, data)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
