"""bayes: convergence in the particle count and the move's tuning, timings, and the shape of the prior.

    python benchmarks/bayes_convergence.py                                   # all four parts
    python benchmarks/bayes_convergence.py --part convergence --episodes 200
    python benchmarks/bayes_convergence.py --part tuning --episodes 200      # on env seed 1
    python benchmarks/bayes_convergence.py --part timing                     # 100 episodes per id
    python benchmarks/bayes_convergence.py --part prior --prior-episodes 100
    python benchmarks/bayes_convergence.py --part convergence timing --episodes 100 --page docs/benchmarks/bayes-convergence.md

Part 1 (convergence): the position MSE (dB) of ``bayes`` on the random and irregular ids at several
particle counts and a few settings of the Liu-West move (shrinkage a, ESS threshold) and of the
random stream (seed), every run ``ship_gym.arena.evaluate(factory, env_id, episodes=N)`` at the
default evaluation seed, so every setting sees the same episodes. Irregular seas at 4096 particles
are only timed (a short probe, extrapolated), unless ``--full``.

Part 2 (tuning): the grid of (shrinkage a, ESS threshold) the defaults were picked from, on
ShipPredictRandomSea-v0 at 1024 particles with episodes of env seed 1 (not the evaluation's).

Part 3 (timing): the wall time of ``evaluate`` with 100 episodes for each ship id at the default
particle count (the leaderboard's run), and the share of it spent inside ``predict``.

Part 4 (prior): how much the Gaussian prior of the wave states costs (zero mean, variance E[A^2]/2
per state: the second moments of the ring ``A (sin b, cos b)``, b uniform; A ~ U(0.2, 0.8) on
random seas, A = A_i(Hs, Tp) exactly on irregular seas), measured with the sea's frequencies known
(a privileged analysis, never an estimator of the arena): the Kalman filter with theta known and
the Gaussian wave prior, against the exact posterior mean under the ring prior -- by sequential
Monte Carlo over the components' polar coordinates on both seas, and on random seas also by
importance sampling from the Gaussian posterior (the two agree). Exact up to Monte Carlo error,
because given theta the likelihood of the wave states is Gaussian and E[x | z, alpha] is linear in
alpha. Next to them the clairvoyant filter and ``bayes`` itself (``--prior-episodes``, default 100).

``--part`` takes one or more parts; ``--page FILE`` also writes their tables as a page, and the
parts' text as JSON beside it.
"""

from __future__ import annotations

import argparse
import math
import time

import gymnasium as gym
import numpy as np

import ship_gym  # noqa: F401  (registers the ids)
from baselines import make_baseline
from harness import add_page_option, check_page_option, page_header, page_meta, write_page
from baselines.bayes import DEFAULT_PARTICLES, ESS_THRESHOLD, SHRINKAGE, BayesEstimator
from ship_gym.arena import evaluate
from ship_gym.threads import as_ship_gym_process
from ship_gym.task import EVAL_SEED

RANDOM_IDS = ("ShipEstimateRandomSea-v0", "ShipPredictRandomSea-v0")
IRREGULAR_IDS = ("ShipEstimateIrregular-v0", "ShipPredictIrregular-v0")
COUNTS = {"random": (256, 1024, 2048, 4096), "irregular": (64, 256, 1024)}
TUNINGS = ({"shrinkage": 0.98}, {"shrinkage": 0.995}, {"ess_threshold": 0.3}, {"seed": 1}, {"seed": 2})


def part_writer():
    """``(lines, out)``: ``out(text)`` prints a line of a part as it runs and keeps it in ``lines``,
    the part's section of the page."""
    lines: list[str] = []

    def out(text: str = "", **_) -> None:
        print(text, flush=True)
        lines.append(text)

    return lines, out


def run(env_id: str, episodes: int, particles: int | None = None, **kwargs):
    """``(result, seconds)`` of one evaluation of bayes (make_baseline, or the estimator with tuning)."""
    if kwargs:
        factory = lambda task: BayesEstimator(task, particles, **kwargs)  # noqa: E731
    else:
        factory = lambda task: make_baseline("bayes", task, particles=particles)  # noqa: E731
    start = time.perf_counter()
    res = evaluate(factory, env_id, episodes=episodes, oracle=False)
    return res, time.perf_counter() - start


def probe_seconds(env_id: str, episodes: int, particles: int, steps: int = 5) -> float:
    """Extrapolated seconds of a whole evaluation from ``steps`` predict calls on ``episodes`` envs."""
    venv = gym.make_vec(env_id, num_envs=episodes, vectorization_mode="vector_entry_point")
    est = make_baseline("bayes", venv.task, particles=particles)
    obs, _ = venv.reset(seed=EVAL_SEED)
    state, start = None, time.perf_counter()
    for _ in range(steps):
        a, state = est.predict(obs, state)
        obs, *_ = venv.step(a)
    seconds = (time.perf_counter() - start) / steps * venv.task.episode_steps
    venv.close()
    return seconds


def convergence(episodes: int, full: bool) -> str:
    lines, out = part_writer()
    out(f"\n## bayes: position MSE (dB), {episodes} episodes per run, default evaluation seed\n")
    out("| id | particles | shrinkage a | ESS threshold | seed | MSE (dB) | change from the fewer particles above (dB) | seconds |")
    out("| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    for env_id in RANDOM_IDS + IRREGULAR_IDS:
        kind = "random" if env_id in RANDOM_IDS else "irregular"
        counts = COUNTS[kind] + ((4096,) if kind == "irregular" and full else ())
        prev = None
        for P in counts:
            res, sec = run(env_id, episodes, P)
            change = "" if prev is None else f"{res.position_mse_db - prev:+.3f}"
            prev = res.position_mse_db
            out(f"| {env_id} | {P} | {SHRINKAGE} | {ESS_THRESHOLD} | 0 | {res.position_mse_db:.3f} | {change} | {sec:.1f} |",
                  flush=True)
        if kind == "irregular" and not full:
            sec = probe_seconds(env_id, episodes, 4096)
            out(f"| {env_id} | 4096 | {SHRINKAGE} | {ESS_THRESHOLD} | 0 | not run | | ~{sec:.0f} (probe) |", flush=True)
        P = DEFAULT_PARTICLES[kind]
        for tuning in TUNINGS:
            kw = {"shrinkage": SHRINKAGE, "ess_threshold": ESS_THRESHOLD, "seed": 0, **tuning}
            res, sec = run(env_id, episodes, P, **kw)
            out(f"| {env_id} | {P} | {kw['shrinkage']} | {kw['ess_threshold']} | {kw['seed']} | "
                  f"{res.position_mse_db:.3f} | | {sec:.1f} |", flush=True)
    return "\n".join(lines) + "\n"


def tuning(episodes: int) -> str:
    """The grid the move's defaults were picked from: ShipPredictRandomSea-v0 (the id most sensitive
    to the move) at 1024 particles, on episodes of env seed 1 -- not the evaluation episodes."""
    lines, out = part_writer()
    out(f"\n## tuning grid: ShipPredictRandomSea-v0, 1024 particles, {episodes} episodes of env seed 1, MSE (dB)\n")
    thresholds = (0.1, 0.2, 0.3, 0.5)
    out("| shrinkage a | " + " | ".join(f"ESS {t}" for t in thresholds) + " |")
    out("| ---: |" + " ---: |" * len(thresholds))
    for a in (0.995, 0.998, 0.999):
        cells = []
        for t in thresholds:
            factory = lambda task, a=a, t=t: BayesEstimator(task, 1024, shrinkage=a, ess_threshold=t)  # noqa: E731
            cells.append(f"{evaluate(factory, RANDOM_IDS[1], episodes=episodes, seed=1, oracle=False).position_mse_db:.3f}")
        out(f"| {a} | " + " | ".join(cells) + " |", flush=True)
    return "\n".join(lines) + "\n"


def timing() -> str:
    lines, out = part_writer()
    out("\n## bayes at its default particle count: 100 episodes per id (ship_gym.arena.evaluate, oracle=False)\n")
    out("| id | particles | MSE (dB) | wall seconds | inside predict (s) |")
    out("| --- | ---: | ---: | ---: | ---: |")
    total = 0.0
    for env_id in ship_gym.ENV_IDS:
        res, sec = run(env_id, 100)
        est = make_baseline("bayes", env_id)
        inside = res.episodes * 200 / res.steps_per_second
        total += sec
        out(f"| {env_id} | {est.n_particles} | {res.position_mse_db:.3f} | {sec:.1f} | {inside:.1f} |", flush=True)
    out(f"\nall six ids: {total:.1f} s")
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------------------------------
# part 3: the prior's shape, with the sea's frequencies known (privileged analysis)
class KnownSea:
    """The unknowns of a BayesEstimator replaced by the episodes' true encounter frequencies (and,
    on irregular seas, amplitudes): one particle, the Kalman filter with theta known."""

    dim = 0

    def __init__(self, we: np.ndarray, var):
        self.n_components = we.shape[0]
        self.we, self.var = we, var

    def draw(self, rng, shape):
        return np.zeros((0,) + tuple(shape))

    def components(self, phi):
        return self.we, self.var, None

    def natural(self, phi):
        return {}


def _unpack(state, est) -> np.ndarray:
    """The wave-state covariances ``(n, m, m)`` of a one-particle belief."""
    m = est.m
    P = np.zeros((state.alpha.shape[1], m, m))
    for i, off in enumerate(est._offsets):
        P[:, i, i:] = state.Pa[off:off + m - i, :, 0].T
        P[:, i:, i] = state.Pa[off:off + m - i, :, 0].T
    return P


def ring_is(alpha, P, amp_range, var, draws, rng):
    """E[alpha | z] under the annulus prior of the random sea (A ~ U(lo, hi), b uniform), by importance
    sampling from the Gaussian posterior N(alpha, P) of the Gaussian-prior filter: weights
    p_ring(alpha) / p_gauss(alpha). Returns the mean ``(n, m)`` and the ESS fraction ``(n,)``."""
    m = alpha.shape[1]
    L = np.linalg.cholesky(P + 1e-12 * np.eye(m))
    x = alpha[:, None, :] + np.einsum("nij,nkj->nki", L, rng.standard_normal((alpha.shape[0], draws, m)))
    r = np.sqrt(x[..., 0::2] ** 2 + x[..., 1::2] ** 2)
    lo, hi = amp_range
    inside = np.all((r >= lo) & (r <= hi), axis=-1)
    logw = np.where(inside, np.sum(-np.log(np.maximum(r, 1e-300)) + r**2 / (2 * var), axis=-1), -np.inf)
    logw -= logw.max(axis=1, keepdims=True)
    w = np.exp(logw)
    w /= w.sum(axis=1, keepdims=True)
    return np.einsum("nk,nkm->nm", w, x), 1.0 / np.sum(w * w, axis=1) / draws


class RingSMC:
    """The posterior of the wave states under the ring prior, by sequential Monte Carlo over the
    polar coordinates (r_i, b_i) of each component (r fixed at A_i on irregular seas, uniform on the
    amplitude range on random seas; b uniform): given theta the likelihood of the wave states is the
    Gaussian ``exp(-alpha^T J alpha / 2 + h^T alpha)``, with ``J = P^-1 - Sigma^-1`` and ``h = P^-1
    alpha_hat`` read off the Gaussian-prior filter, so particles are reweighted by its increments,
    resampled (systematic) when their ESS halves, and moved by random-walk Metropolis-Hastings on
    that exact target."""

    def __init__(self, n, draws, n_comp, radius, amp_range, rng, moves=4):
        self.rng, self.M, self.moves, self.range = rng, draws, moves, amp_range
        self.fixed = radius is not None
        self.b = rng.uniform(0, 2 * np.pi, (n, draws, n_comp))
        self.r = (np.broadcast_to(radius[:, None, :], self.b.shape).copy() if self.fixed
                  else rng.uniform(*amp_range, size=self.b.shape))
        self.logw = np.full((n, draws), -np.log(draws))
        self.old = np.zeros((n, draws))
        self.ess, self.accept = [], []

    @staticmethod
    def loglik(r, b, J, h):
        a = np.empty(r.shape[:-1] + (2 * r.shape[-1],))
        a[..., 0::2], a[..., 1::2] = r * np.sin(b), r * np.cos(b)
        return -0.5 * np.sum(np.matmul(a, J) * a, axis=-1) + np.einsum("nkm,nm->nk", a, h), a

    def update(self, J, h):
        new, a = self.loglik(self.r, self.b, J, h)
        self.logw += new - self.old
        self.old = new
        self.logw -= np.logaddexp.reduce(self.logw, axis=1, keepdims=True)
        w = np.exp(self.logw)
        mean = np.einsum("nk,nkm->nm", w, a)
        ess = 1.0 / np.sum(w * w, axis=1)
        self.ess.append(float(ess.min()) / self.M)
        rows = np.flatnonzero(ess < self.M / 2)
        if rows.size:
            self._rejuvenate(rows, w[rows], J[rows], h[rows])
        return mean

    def _rejuvenate(self, rows, w, J, h):
        rng, M = self.rng, self.M
        cum = np.cumsum(w, axis=1)
        cum[:, -1] = 1.0
        shift = np.arange(rows.size)[:, None]
        pos = (rng.random((rows.size, 1)) + np.arange(M)) / M
        anc = np.searchsorted((cum + shift).ravel(), (pos + shift).ravel(), side="right").reshape(rows.size, M)
        anc = np.minimum(anc - shift * M, M - 1)
        b = np.take_along_axis(self.b[rows], anc[..., None], 1)
        r = np.take_along_axis(self.r[rows], anc[..., None], 1)
        old = np.take_along_axis(self.old[rows], anc, 1)
        lo, hi = self.range
        for _ in range(self.moves):
            conc = np.abs(np.mean(np.exp(1j * b), axis=1))  # circular spread of each component's phase
            sb = np.clip(0.5 * np.sqrt(-2 * np.log(np.clip(conc, 1e-12, 1 - 1e-16))), 1e-4, 2.0)[:, None, :]
            bp = b + sb * rng.standard_normal(b.shape)
            rp = r
            if not self.fixed:
                rp = r + np.clip(0.5 * r.std(axis=1), 1e-4, 0.3)[:, None, :] * rng.standard_normal(r.shape)
                rp = np.where(rp < lo, 2 * lo - rp, rp)
                rp = np.where(rp > hi, 2 * hi - rp, rp)
            lp, _ = self.loglik(rp, bp, J, h)
            ok = np.log(rng.random(lp.shape)) < lp - old
            b, r, old = np.where(ok[..., None], bp, b), np.where(ok[..., None], rp, r), np.where(ok, lp, old)
            self.accept.append(float(ok.mean()))
        self.b[rows], self.r[rows], self.old[rows] = b, r, old
        self.logw[rows] = -np.log(M)


def theta_known(env_id: str, episodes: int, draws: int = 1000) -> dict:
    """Position MSE (dB), over the episode and its first 20 steps, of the theta-known Kalman filter
    with the Gaussian wave prior, and of the exact posterior mean under the ring prior (SMC; on
    random seas also by importance sampling)."""
    venv = gym.make_vec(env_id, num_envs=episodes, vectorization_mode="vector_entry_point")
    task = venv.task
    obs, info = venv.reset(seed=EVAL_SEED)
    comps = np.asarray(info["sea"])[:, 2:].reshape(episodes, -1, 4)
    we = comps[..., 3].T[:, :, None]
    N, random_sea = task.n_components, task.sea_kind == "random"
    amp_range = task.sea_prior.get("amplitude", (0.0, 0.0))
    if random_sea:
        lo, hi = amp_range
        var = (hi**3 - lo**3) / (3 * (hi - lo)) / 2
        var_arg, var_m, radius = np.full(N, var), np.full((episodes, 2 * N), var), None
    else:
        A = comps[..., 0]
        var_arg, var_m, radius = (A.T**2 / 2)[:, :, None], np.repeat(A**2 / 2, 2, axis=1), A
    est = BayesEstimator(task, sea=KnownSea(we, var_arg), dtype="float64")
    rng = np.random.default_rng(0)
    smc = RingSMC(episodes, draws, N, radius, amp_range, rng)
    T, h = task.episode_steps, task.horizon_steps
    q, out, is_ess = [], {"gauss": [], "ring (SMC)": [], "ring (IS)": []}, []
    state, start = None, np.ones(episodes, dtype=bool)
    for _ in range(T):
        q.append(info["state"][:, 0].copy())
        a, state = est.predict(obs, state, start)
        start = np.zeros(episodes, dtype=bool)
        out["gauss"].append(a[:, 0].astype(float))
        P, alpha = _unpack(state, est), state.alpha[:, :, 0].T
        Pinv = np.linalg.inv(P)
        J = Pinv - np.einsum("ni,ij->nij", 1.0 / var_m, np.eye(2 * N))
        means = {"ring (SMC)": smc.update(0.5 * (J + np.swapaxes(J, 1, 2)), np.einsum("nij,nj->ni", Pinv, alpha))}
        if random_sea:
            means["ring (IS)"], frac = ring_is(alpha, P, amp_range, var, 4 * draws, rng)
            is_ess.append(float(frac.min()))
        D = state.D[:, :, :, 0]  # (2, m, n): E[x_s | z, alpha] = y + D alpha, linear in alpha
        if h:
            G = (est.h0[0] * D[0] + est.h0[1] * D[1]).reshape(N, 2, episodes)
            fs, fc = state.fh[:, 0, :, 0], state.fh[:, 1, :, 0]
            cc, ss = state.C[0, :, :, 0], state.C[1, :, :, 0]
            G[:, 0] += fs * cc - fc * ss
            G[:, 1] += fs * ss + fc * cc
            row, base = G.reshape(-1, episodes), est.h0 @ state.yhat
        else:
            row, base = D[0], state.yhat[0]
        for key, mean in means.items():
            out[key].append(base + np.einsum("mn,nm->n", row, mean))
        obs, _, _, _, info = venv.step(a)
    venv.close()
    q = np.array(q)

    def scores(est_q):
        est_q = np.array(est_q)
        e2 = (est_q[: T - h] - q[h:]) ** 2 if h else (est_q - q) ** 2
        return 10 * math.log10(e2.mean()), 10 * math.log10(e2[:20].mean())

    res = {key: scores(v) for key, v in out.items() if v}
    res["smc"] = (min(smc.ess), float(np.mean(smc.accept)) if smc.accept else math.nan)
    res["is"] = min(is_ess) if is_ess else math.nan
    return res


def prior(episodes: int) -> str:
    lines, out = part_writer()
    out(f"\n## the wave prior's shape, {episodes} episodes per id (position MSE in dB; first 20 steps in brackets)\n")
    out("| id | clairvoyant | theta known, Gaussian prior | theta known, ring prior (SMC) | theta known, ring prior (IS) "
          "| bayes | SMC: min ESS, MH acceptance; IS: min ESS |")
    out("| --- | ---: | ---: | ---: | ---: | ---: | ---: |")
    for env_id in RANDOM_IDS + IRREGULAR_IDS:
        known = theta_known(env_id, episodes)
        matched = evaluate("kalman-matched", env_id, episodes=episodes, oracle=False)
        bayes, _ = run(env_id, episodes)
        both = lambda res: (res.position_mse_db, 10 * math.log10(np.mean(res.per_step_mse[:20])))  # noqa: E731
        fmt = lambda s: f"{s[0]:.3f} ({s[1]:.2f})"  # noqa: E731
        diag = f"{known['smc'][0]:.2f}, {known['smc'][1]:.2f}" + ("" if math.isnan(known["is"]) else f"; {known['is']:.3f}")
        out(f"| {env_id} | {fmt(both(matched))} | {fmt(known['gauss'])} | {fmt(known['ring (SMC)'])} | "
              f"{fmt(known['ring (IS)']) if 'ring (IS)' in known else 'n/a'} | {fmt(both(bayes))} | {diag} |", flush=True)
    return "\n".join(lines) + "\n"


PARTS = ("convergence", "tuning", "timing", "prior")
PART_TITLES = {"convergence": "convergence", "tuning": "tuning", "timing": "cost", "prior": "the wave prior's shape"}


def render_page(data: dict) -> str:
    """The page of a run's data: the header, then each part's tables as the run printed them."""
    about = ("Of `bayes`: the convergence in its particle count and its move's tuning, its cost, or what the Gaussian "
             "prior of the wave states costs against the exact ring prior with the sea's frequencies known (a "
             "privileged analysis), as the command's parts say. Every run is `ship_gym.arena.evaluate` at the default evaluation seed unless its heading "
             "says otherwise; the seconds vary with the machine's load, the MSEs do not.")
    parts = [part for part in PARTS if part in data["parts"]]
    title = "bayes: " + ", ".join(PART_TITLES[part] for part in parts)
    return page_header(title, data["meta"], about) + "".join(data["parts"][part] for part in parts)


def main(argv=None) -> int:
    as_ship_gym_process()
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--part", nargs="+", choices=(*PARTS, "all"), default=["all"], help="the parts to run")
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--prior-episodes", type=int, default=100)
    parser.add_argument("--full", action="store_true", help="also run the irregular ids at 4096 particles")
    add_page_option(parser)
    args = parser.parse_args(argv)
    check_page_option(parser, args)
    if min(args.episodes, args.prior_episodes) < 1:
        parser.error("--episodes and --prior-episodes must be at least 1")
    chosen = PARTS if "all" in args.part else [p for p in PARTS if p in args.part]
    runs = {"convergence": lambda: convergence(args.episodes, args.full), "tuning": lambda: tuning(args.episodes),
            "timing": timing, "prior": lambda: prior(args.prior_episodes)}
    data = {"meta": page_meta("bayes_convergence.py", argv), "parts": {part: runs[part]() for part in chosen}}
    if args.page is not None:
        write_page(args.page, render_page(data), data)
    return 0

if __name__ == "__main__":
    raise SystemExit(main())
