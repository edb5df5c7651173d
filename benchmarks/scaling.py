"""How the native vector env's cost grows with ``num_envs`` and with the sea's components.

    python benchmarks/scaling.py [--quick] [--out results/scaling.png] [--repeats 2]
                                 [--num-envs 1 4 16 ... 65536] [--components 3 6 12 24 48]

* against ``num_envs`` (1 ... 65 536): env-steps/s of the paper, random and irregular seas' vector
  envs, each against CartPole-v1's native vector env at the same ``num_envs`` timed beside it, and
  the bytes of the simulator's buffers per sub-environment;
* against the sea's components (3 ... 48, a random sea of that many, at 4 096 sub-environments):
  ns per env-step, beside the dense per-env product ``x <- F x`` of as many states (the O(N^2)
  propagation the simulator replaced);
* log-log slopes of the cost (0: flat, 1: linear, 2: quadratic), a linear fit in the components,
  and a PNG of the curves with the anchor on the same axes.

Every timing is steady state: one chunk of warm-up steps, then at least 400 steps (two episode
ends among them), best of ``--repeats``. The rows are :class:`harness.BenchRow`, printed as one
table.
"""
from __future__ import annotations

import argparse
import os
import time
from dataclasses import dataclass

import gymnasium as gym
import numpy as np

from harness import ANCHOR_ID, VECTOR_ENVS, BenchRow, format_table, timed_steps, vector_target
from ship_gym.threads import as_ship_gym_process

SCALING_IDS = ("ShipEstimate-v0", "ShipEstimateRandomSea-v0", "ShipEstimateIrregular-v0")
SCALING_NUM_ENVS = (1, 4, 16, 64, 256, 1024, 4096, 16384, 65536)
SCALING_COMPONENTS = (3, 6, 12, 24, 48)
SCALING_WARMUP = 64
"""Steps run before a scaling timing (one chunk: every buffer touched once), then
:func:`scaling_steps` steps are timed, two autoresets among them: steady state."""


def scaling_steps(num_envs: int) -> int:
    """Timed steps at ``num_envs`` sub-environments: 400 (two episode ends) and more for small
    batches, whose steps take microseconds."""
    return int(min(4000, max(400, 2**21 // num_envs)))


def components_vector_env(num_envs: int, n_components: int, sea: str = "random"):
    """``ShipEstimateRandomSea-v0``'s native vector env on a sea of ``n_components`` components
    drawn as the random sea's (amplitude, frequency, phase each; speed and heading), or the
    irregular sea's JONSWAP split into that many bands: the id's vector env with its simulator
    built for that many components (the ids fix the count; the simulator takes any)."""
    from ship_gym.envs.simulator import ShipSimulator

    env_id = "ShipEstimateRandomSea-v0" if sea == "random" else "ShipEstimateIrregular-v0"
    venv = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point")
    inner = venv.unwrapped
    inner._sim = ShipSimulator(inner.base_model, sea, num_envs, n_components=n_components)
    return venv


@dataclass(frozen=True)
class ScalingPoint:
    """One timing of the scaling benchmark: env-steps/s of a native vector env and, for the ship
    ids, the bytes of its simulator's buffers per sub-environment."""

    label: str
    num_envs: int
    n_components: int | None
    rate: float
    bytes_per_env: float | None

    @property
    def ns_per_env_step(self) -> float:
        return 1e9 / self.rate


def scaling_point(env_id: str, num_envs: int, steps: int, n_components: int | None = None,
                  seed: int = 0) -> ScalingPoint:
    """Env-steps/s of the id's native vector env in steady state (:data:`SCALING_WARMUP`), with
    ``n_components`` a random sea of that many components (:func:`components_vector_env`)."""
    venv = (gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point")
            if n_components is None else components_vector_env(num_envs, n_components))
    try:
        venv.reset(seed=seed)
        seconds = timed_steps(venv, steps, SCALING_WARMUP)
        sim = getattr(venv.unwrapped, "_sim", None)
        per_env = sim.nbytes() / num_envs if sim is not None else None
    finally:
        venv.close()
    label = env_id if n_components is None else f"random sea of {n_components} components"
    return ScalingPoint(label, num_envs, n_components, num_envs * steps / seconds, per_env)


def dense_product_ns(n_components: int, num_envs: int = 4096, steps: int = 16) -> float:
    """ns per env-step of the dense per-env product ``x <- F x`` (``einsum("mij,jm->im")``, the
    propagation before the structured one) for ``2 + 2 N`` states: the quadratic reference."""
    d = 2 + 2 * n_components
    rng = np.random.default_rng(0)
    F = rng.standard_normal((num_envs, d, d)) / d
    x = rng.standard_normal((d, num_envs))
    start = time.perf_counter()
    for _ in range(steps):
        x = np.einsum("mij,jm->im", F, x)
    return (time.perf_counter() - start) / (steps * num_envs) * 1e9


@dataclass
class ScalingResult:
    """The scaling benchmark's points (best of the repeats) and their fits."""

    num_envs: list  # ScalingPoint of SCALING_IDS and the anchor at every num_envs
    components: list  # ScalingPoint of the random sea at every number of components
    anchor_components: ScalingPoint  # the anchor at the components' num_envs
    dense_ns: dict  # n_components -> ns per env-step of the dense product

    def fits(self) -> dict:
        """Log-log slopes: ns per env-step against num_envs (from 256, past numpy's per-call cost,
        and from 4096) for each id, and against the number of components (a linear cost has slope <= 1, a
        quadratic one 2); the linear fit ``a + b N`` of the components' cost; the dense product's
        slope for comparison."""
        out = {}
        for label in dict.fromkeys(p.label for p in self.num_envs):
            for low in (256, VECTOR_ENVS):
                pts = [p for p in self.num_envs if p.label == label and p.num_envs >= low]
                if len(pts) >= 2:
                    out[f"{label}: slope of ns/env-step vs num_envs (>= {low})"] = _slope(
                        [p.num_envs for p in pts], [p.ns_per_env_step for p in pts])
        N = [p.n_components for p in self.components]
        ns = [p.ns_per_env_step for p in self.components]
        if len(N) >= 2:
            out["components: slope of ns/env-step vs N (log-log)"] = _slope(N, ns)
            b, a = np.polyfit(N, ns, 1)
            out["components: ns/env-step = a + b N, a"] = float(a)
            out["components: ns/env-step = a + b N, b (ns per component)"] = float(b)
            big = [(n, v) for n, v in zip(N, ns) if n >= 12]
            if len(big) >= 2:
                out["components: slope of ns/env-step vs N (log-log, N >= 12)"] = _slope(*zip(*big))
        if len(self.dense_ns) >= 2:
            out["dense product: slope of ns/env-step vs N (log-log)"] = _slope(list(self.dense_ns), list(self.dense_ns.values()))
        return out


def _slope(x, y) -> float:
    return float(np.polyfit(np.log(np.asarray(x, float)), np.log(np.asarray(y, float)), 1)[0])


def measure_scaling(num_envs=SCALING_NUM_ENVS, components=SCALING_COMPONENTS, ids=SCALING_IDS,
                    components_envs: int = VECTOR_ENVS, repeats: int = 2, steps=scaling_steps,
                    dense: bool = True, progress=None) -> ScalingResult:
    """Best of ``repeats`` of every point, the anchor interleaved with the ship ids at each size."""
    best: dict = {}

    def keep(key, point):
        if key not in best or point.rate > best[key].rate:
            best[key] = point

    for _ in range(max(1, repeats)):
        for n in num_envs:
            for env_id in (ANCHOR_ID, *ids):
                keep((env_id, n), scaling_point(env_id, n, steps(n)))
                if progress:
                    progress(f"{env_id} @{n}")
        keep((ANCHOR_ID, components_envs), scaling_point(ANCHOR_ID, components_envs, steps(components_envs)))
        for N in components:
            keep(("components", N), scaling_point("ShipEstimateRandomSea-v0", components_envs, steps(components_envs), N))
            if progress:
                progress(f"{N} components @{components_envs}")
    dense_ns = {}
    if dense:
        for N in components:
            dense_ns[N] = min(dense_product_ns(N, components_envs) for _ in range(max(1, repeats)))
    return ScalingResult(
        [best[(i, n)] for n in num_envs for i in (ANCHOR_ID, *ids)],
        [best[("components", N)] for N in components], best[(ANCHOR_ID, components_envs)], dense_ns)


def scaling_rows(result: ScalingResult) -> list[BenchRow]:
    """The table's rows: every ship point against the anchor's native vector env at the same
    num_envs, per CPU-second (the 4096 targets: >= 0.9x paper sea, >= 0.8x random, >= 0.6x irregular)."""
    anchors = {p.num_envs: p for p in result.num_envs if p.label == ANCHOR_ID}
    rows = []
    for p in result.num_envs:
        if p.label == ANCHOR_ID:
            continue
        target = vector_target(p.label) if p.num_envs == VECTOR_ENVS else None
        rows.append(BenchRow(
            "scaling: num_envs", f"{p.label}, native vector env @{p.num_envs} ({p.ns_per_env_step:.0f} ns/env-step, "
            f"{p.bytes_per_env:,.0f} B/env)", "env-steps per CPU-s", p.rate, f"{ANCHOR_ID}, native vector env @{p.num_envs}",
            anchors[p.num_envs].rate, target))
    a = result.anchor_components
    for p in result.components:
        dense = result.dense_ns.get(p.n_components)
        extra = f", dense F x alone {dense:.0f} ns" if dense is not None else ""
        rows.append(BenchRow(
            "scaling: components", f"{p.label}, native vector env @{p.num_envs} ({p.ns_per_env_step:.0f} ns/env-step"
            f"{extra}, {p.bytes_per_env:,.0f} B/env)", "env-steps per CPU-s", p.rate, f"{ANCHOR_ID}, native vector env @{a.num_envs}",
            a.rate, None))
    return rows


def scaling_plot(result: ScalingResult, path: str) -> str:
    """Four panels: env-steps/s and ns per env-step against num_envs (the anchor on the same
    axes), ns per env-step against the number of components (the anchor's level and the dense
    product's quadratic growth beside it), bytes per sub-environment against the number of
    components (a dense F's for comparison)."""
    from matplotlib.ticker import NullFormatter

    from ship_gym.envs.render import pyplot
    from ship_gym.io import atomic_write

    plt = pyplot()
    fig, axes = plt.subplots(2, 2, figsize=(13, 9.6), dpi=100)
    colors = {ANCHOR_ID: "black", "ShipEstimate-v0": "tab:blue", "ShipEstimateRandomSea-v0": "tab:orange",
              "ShipEstimateIrregular-v0": "tab:green"}
    names = {ANCHOR_ID: "CartPole-v1 (anchor)", "ShipEstimate-v0": "paper sea (3 components)",
             "ShipEstimateRandomSea-v0": "random sea (3 components)",
             "ShipEstimateIrregular-v0": "irregular sea (12 components)"}
    labels = list(dict.fromkeys(p.label for p in result.num_envs))
    sizes = sorted({p.num_envs for p in result.num_envs})
    for ax, key, ylabel, title in (
            (axes[0, 0], "rate", "env-steps per CPU-s", "throughput against num_envs"),
            (axes[0, 1], "ns", "ns per env-step", "cost per env-step against num_envs")):
        for label in labels:
            pts = [p for p in result.num_envs if p.label == label]
            y = [p.rate if key == "rate" else p.ns_per_env_step for p in pts]
            ax.plot([p.num_envs for p in pts], y, "o--" if label == ANCHOR_ID else "o-", color=colors.get(label),
                    label=names.get(label, label), lw=1.6, ms=4)
        ax.axvline(VECTOR_ENVS, color="0.75", lw=1, zorder=0)
        ax.set(xscale="log", yscale="log", xlabel="num_envs", ylabel=ylabel,
               title=f"native vector env: {title} (steady state)")
        ax.set_xticks(sizes)
        ax.set_xticklabels([f"{n:,}" for n in sizes], fontsize=8)
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.grid(True, which="major", alpha=0.35)
        ax.legend(fontsize=8)

    N = [p.n_components for p in result.components]
    ns = [p.ns_per_env_step for p in result.components]
    fits = result.fits()
    ax = axes[1, 0]
    slope = fits.get("components: slope of ns/env-step vs N (log-log, N >= 12)",
                     fits.get("components: slope of ns/env-step vs N (log-log)", float("nan")))
    ax.plot(N, ns, "o-", color="tab:orange", lw=1.8,
            label=f"random-sea env, structured simulator (log-log slope {slope:.2f} for N >= 12)")
    b = fits.get("components: ns/env-step = a + b N, b (ns per component)")
    a = fits.get("components: ns/env-step = a + b N, a")
    if b is not None:
        xs = np.linspace(min(N), max(N), 50)
        ax.plot(xs, a + b * xs, color="tab:orange", alpha=0.3, lw=5, label=f"linear fit: {a:.0f} + {b:.1f} N ns")
    if result.dense_ns:
        dslope = fits["dense product: slope of ns/env-step vs N (log-log)"]
        ax.plot(list(result.dense_ns), list(result.dense_ns.values()), "s:", color="0.45",
                label=f"the dense per-env F x alone (log-log slope {dslope:.2f})")
    anchor = result.anchor_components
    ax.axhline(anchor.ns_per_env_step, color="black", ls="--", lw=1.2,
               label=f"CartPole-v1 @{anchor.num_envs:,}: {anchor.ns_per_env_step:.0f} ns")
    ax.set(xscale="log", yscale="log", xlabel="wave components N (2 + 2N states)", ylabel="ns per env-step",
           title=f"cost against the sea's components (@{result.components[0].num_envs:,} sub-environments)")
    ax.set_xticks(N)
    ax.set_xticklabels([str(n) for n in N])
    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.grid(True, which="major", alpha=0.35)
    ax.legend(fontsize=8, loc="upper left")

    ax = axes[1, 1]
    ax.plot(N, [p.bytes_per_env / 1024 for p in result.components], "o-", color="tab:orange",
            label="simulator's buffers per sub-environment, random-sea env")
    ax.plot(N, [(2 + 2 * n) ** 2 * 8 / 1024 for n in N], "s:", color="0.45", label="one dense F alone, (2 + 2N)^2 x 8 B")
    for label in SCALING_IDS:
        p = next((p for p in result.num_envs if p.label == label and p.num_envs == VECTOR_ENVS), None)
        if p is not None:
            ax.plot([12 if "Irregular" in label else 3], [p.bytes_per_env / 1024], "^", color=colors[label], ms=8,
                    label=f"{names[label]} @{VECTOR_ENVS:,}")
    ax.set(xscale="log", yscale="log", xlabel="wave components N", ylabel="KiB per sub-environment",
           title="memory per sub-environment")
    ax.set_xticks(N)
    ax.set_xticklabels([str(n) for n in N])
    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.grid(True, which="major", alpha=0.35)
    ax.legend(fontsize=8, loc="upper left")
    fig.tight_layout()
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    try:
        atomic_write(path, lambda f: fig.savefig(f, format="png", dpi=100))
    finally:
        plt.close(fig)
    return path


SCALING_PNG = os.path.join("results", "scaling.png")


def run_scaling(quick: bool = False, png: str = SCALING_PNG, repeats: int | None = None,
                num_envs: tuple[int, ...] | None = None, components: tuple[int, ...] = SCALING_COMPONENTS) -> str:
    """The scaling benchmark as one table, its fits and the PNG (``--quick``: up to 16384
    sub-environments, one repeat; ``num_envs`` and ``components`` instead of the defaults)."""
    num_envs = num_envs or (SCALING_NUM_ENVS[:-1] if quick else SCALING_NUM_ENVS)
    result = measure_scaling(num_envs=num_envs, components=components,
                             repeats=repeats if repeats is not None else 1 if quick else 2)
    title = (f"benchmarks/scaling.py{' --quick' if quick else ''}: steady-state env-steps/s of the native vector env, "
             "each against CartPole-v1's native vector env at the same num_envs, measured in the same run")
    lines = [format_table(scaling_rows(result), title), "", "fits (log-log slope 0: flat; 1: linear; 2: quadratic):"]
    lines += [f"  {k}: {v:.3g}" for k, v in result.fits().items()]
    lines.append(f"wrote {scaling_plot(result, png)}")
    return "\n".join(lines)


def main(argv=None) -> int:
    as_ship_gym_process()
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="up to 16,384 sub-environments, one repeat")
    parser.add_argument("--out", default=SCALING_PNG, help="the PNG (default %(default)s)")
    parser.add_argument("--repeats", type=int, default=None, help="timings per point, the best kept (default 2, quick 1)")
    parser.add_argument("--num-envs", type=int, nargs="+", default=None)
    parser.add_argument("--components", type=int, nargs="+", default=list(SCALING_COMPONENTS))
    args = parser.parse_args(argv)
    print(run_scaling(args.quick, args.out, args.repeats, args.num_envs, tuple(args.components)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
