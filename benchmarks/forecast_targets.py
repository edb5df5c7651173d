"""The forecast tier against its targets: calibration of the matched filter, the learned forecasters
against ``bayes``, and the recorded sea's horizons.

    python benchmarks/forecast_targets.py                       # 1 000 episodes at the evaluation seed
    python benchmarks/forecast_targets.py --episodes 200 --page docs/benchmarks/forecast-targets.md

Every run is ``ship_gym.arena.evaluation.evaluate`` (the one scorer) on the held-out episodes of
the evaluation seed 10 000 000, every entrant of an id on the same episodes.

* **ShipForecast-v0**, ``kalman-matched`` (the optimal forecast on the paper sea): the coverage of
  its central 90 % interval at every lead (target 90 +- 1 %), and its mean log score against the
  value its own Riccati covariances imply for a calibrated Gaussian forecast,
  ``mean_l mean_k (-log(2 pi)/2 - log s_l(k) - 1/2)`` (target within 0.005 nats), on
  ``--matched-episodes`` (10 000): over 1 000 episodes the mean log score's own 95 % interval is
  about +-0.008 nats, wider than the target.
* **ShipForecastRandomSea-v0, ShipForecastIrregular-v0**: ``bayes`` and every shipped learned
  forecaster of the id. Per lead the paired gap ``mean_i (LS_bayes,il - LS_il)`` with its 95 %
  interval; targets for the best learned forecaster: the gap at most 0.03 nats at every lead, its
  throughput inside ``predict`` at least 100x that of ``bayes`` per CPU-second of this process
  (:class:`CPUTimed`: what a shared machine's load does not move; the wall-clock rate is shown
  beside it), its calibration error at most 2 points.
* **ShipForecastRecorded-v0**: the usable horizon and the calibration error of every family, over
  every record and in the Gullfaks storm alone; whether the forecaster trained on the records'
  training windows reaches further than the one trained on the irregular simulated sea.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from harness import add_page_option, check_page_option, page_header, page_meta, write_page  # noqa: E402
from ship_gym.arena.entrants import BAYES, ORACLE, default_entrants, resolve_entrant  # noqa: E402
from ship_gym.arena.evaluation import evaluate  # noqa: E402
from ship_gym.arena.intervals import difference_interval  # noqa: E402
from ship_gym.arena.leaderboard import horizon_text, markdown_table  # noqa: E402
from ship_gym.io import json_value  # noqa: E402
from ship_gym.task import EVAL_SEED  # noqa: E402
from ship_gym.threads import as_ship_gym_process  # noqa: E402

COVERAGE_TARGET = (0.89, 0.91)
RICCATI_TARGET = 0.005
GAP_TARGET = 0.03
SPEED_TARGET = 100.0
CALIBRATION_TARGET = 2.0
BOUND_IDS = ("ShipForecastRandomSea-v0", "ShipForecastIrregular-v0")
RECORDED = "ShipForecastRecorded-v0"
RECORDED_ENTRANTS = ("kalman-matched", "bayes", "kalman-augmented", "lainiotis", "kalman-mismatched", "measurement",
                     "climatology")


class CPUTimed:
    """An estimator whose ``predict`` counts the CPU-seconds of this process spent inside it and
    the env-steps it answered (every thread of the process counts: the arena runs one)."""

    def __init__(self, estimator):
        self.estimator = estimator
        self.cpu_seconds, self.env_steps = 0.0, 0

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        start = time.process_time()
        try:
            return self.estimator.predict(observation, state=state, episode_start=episode_start,
                                          deterministic=deterministic)
        finally:
            self.cpu_seconds += time.process_time() - start
            self.env_steps += len(observation)

    @property
    def cpu_steps_per_second(self) -> float:
        return self.env_steps / self.cpu_seconds if self.cpu_seconds > 0 else math.inf


def run(name: str, env_id: str, episodes: int, keep_trace: bool = False):
    return evaluate(resolve_entrant(name), env_id, episodes=episodes, seed=EVAL_SEED, oracle=False,
                    keep_trace=keep_trace)


def timed_run(name: str, env_id: str, episodes: int):
    """The run of :func:`run` and its entrant's env-steps per CPU-second inside ``predict``."""
    entrant, timed = resolve_entrant(name), []

    def make(task):
        timed.append(CPUTimed(entrant.build(task)))
        return timed[-1]

    try:
        res = evaluate(make, env_id, episodes=episodes, seed=EVAL_SEED, oracle=False)
    finally:
        entrant.close()
    res.entrant = name
    return res, timed[0].cpu_steps_per_second


def agents_of(env_id: str) -> list[str]:
    """The shipped learned agents that run on ``env_id`` (trained for it, or for its simulated sea)."""
    return [e.name for e in default_entrants() if e.kind == "agent" and env_id in (e.env_ids or ())]


def per_lead_ls(result) -> np.ndarray:
    """``(E, L + 1)``: each episode's mean log score at each lead."""
    return np.concatenate(result.score.sums["ls"])


def matched_section(episodes: int) -> dict:
    res = run(ORACLE, "ShipForecast-v0", episodes, keep_trace=True)
    log_std = res.trace["forecast"][:, :, 1, :]  # (episodes kept, T, L + 1): the Riccati variances, data-free
    T, L = log_std.shape[1], log_std.shape[2] - 1
    expected = float(np.mean([np.mean(-0.5 * math.log(2 * math.pi) - log_std[0, :T - lead, lead] - 0.5)
                              for lead in range(L + 1)]))
    cover = np.asarray(res.per_lead["coverage_90"])
    return {"episodes": res.episodes, "coverage_90_min": float(cover.min()), "coverage_90_max": float(cover.max()),
            "coverage_50_min": float(np.min(res.per_lead["coverage_50"])),
            "coverage_50_max": float(np.max(res.per_lead["coverage_50"])),
            "log_score": res.log_score, "log_score_ci": res.log_score_ci, "riccati_log_score": expected,
            "same_variances_every_episode": bool(np.all(log_std == log_std[:1])),
            "coverage_met": bool(COVERAGE_TARGET[0] <= cover.min() and cover.max() <= COVERAGE_TARGET[1]),
            "riccati_met": bool(abs(res.log_score - expected) <= RICCATI_TARGET)}


def bound_section(env_id: str, episodes: int) -> dict:
    bayes, bayes_cpu = timed_run(BAYES, env_id, episodes)
    ref = per_lead_ls(bayes)
    rows = []
    for name in agents_of(env_id):
        res, cpu = timed_run(name, env_id, episodes)
        x = per_lead_ls(res)
        gaps = ref.mean(axis=0) - x.mean(axis=0)
        upper = np.array([difference_interval(ref[:, j], x[:, j])[1] for j in range(x.shape[1])])
        speed = cpu / bayes_cpu
        rows.append({"entrant": name, "log_score": res.log_score, "gap_nats": bayes.log_score - res.log_score,
                     "max_lead_gap": float(gaps.max()), "max_lead_gap_upper": float(upper.max()),
                     "worst_lead_s": float(res.lead_times[int(gaps.argmax())]),
                     "calibration_error": res.calibration_error, "usable_horizon_s": res.usable_horizon_s,
                     "steps_per_second": res.steps_per_second, "cpu_steps_per_second": cpu, "speed_ratio": speed,
                     "wall_speed_ratio": res.steps_per_second / bayes.steps_per_second,
                     "gap_met": bool(gaps.max() <= GAP_TARGET), "speed_met": bool(speed >= SPEED_TARGET),
                     "calibration_met": bool(res.calibration_error <= CALIBRATION_TARGET)})
    rows.sort(key=lambda r: r["max_lead_gap"])
    return {"episodes": bayes.episodes, "bayes": {"log_score": bayes.log_score, "steps_per_second": bayes.steps_per_second,
                                                  "cpu_steps_per_second": bayes_cpu,
                                                  "calibration_error": bayes.calibration_error,
                                                  "usable_horizon_s": bayes.usable_horizon_s},
            "agents": rows}


def recorded_section(episodes: int) -> dict:
    rows = []
    for name in RECORDED_ENTRANTS + tuple(agents_of(RECORDED)):
        res = run(name, RECORDED, episodes)
        storm = res.per_record.get("gullfaks", {})
        rows.append({"entrant": name, "log_score": res.log_score, "usable_horizon_s": res.usable_horizon_s,
                     "usable_horizon_s_ci": res.usable_horizon_s_ci, "calibration_error": res.calibration_error,
                     "gullfaks_usable_horizon_s": storm.get("usable_horizon_s", math.nan),
                     "gullfaks_calibration_error": storm.get("calibration_error", math.nan),
                     "gullfaks_episodes": storm.get("episodes", 0)})
    return {"episodes": episodes, "rows": rows}


def yes(flag: bool) -> str:
    return "met" if flag else "not met"


def render_page(data: dict) -> str:
    """The page of one run's ``data`` (its ``meta`` and its sections), as ``--page`` writes it."""
    report = {k: v for k, v in data.items() if k != "meta"}
    out = [page_header("The forecast targets", data["meta"], f"Evaluation seed {EVAL_SEED:,}; every run is "
                       "`ship_gym.arena.evaluation.evaluate` on the same held-out episodes.").rstrip("\n")]
    m = report.get("matched")
    if m:
        out.append(f"## ShipForecast-v0: the matched filter ({m['episodes']} episodes)\n\n"
                   "| quantity | measured | target | |\n|---|---:|---|---|\n"
                   f"| 90 % coverage, least and greatest over the leads | {100 * m['coverage_90_min']:.2f} – "
                   f"{100 * m['coverage_90_max']:.2f} % | 90 ± 1 % at every lead | {yes(m['coverage_met'])} |\n"
                   f"| 50 % coverage, least and greatest | {100 * m['coverage_50_min']:.2f} – {100 * m['coverage_50_max']:.2f} % | | |\n"
                   f"| mean log score, ± its 95 % interval over episodes | {m['log_score']:.4f} ± "
                   f"{(float(m['log_score_ci'][1]) - float(m['log_score_ci'][0])) / 2:.4f} nats | | |\n"
                   f"| its Riccati value | {m['riccati_log_score']:.4f} nats | within {RICCATI_TARGET} nats: "
                   f"{abs(m['log_score'] - m['riccati_log_score']):.4f} | {yes(m['riccati_met'])} |")
    for env_id, sec in report.get("bound", {}).items():
        b = sec["bayes"]
        lines = [f"## {env_id}: the learned forecasters against bayes ({sec['episodes']} episodes)",
                 f"`bayes`: mean log score {b['log_score']:.4f} nats, calibration error {b['calibration_error']:.2f} "
                 f"points, {b['cpu_steps_per_second']:,.0f} env-steps per CPU-second ({b['steps_per_second']:,.0f} "
                 "per second of wall time).",
                 markdown_table(
                     ["agent", "log score (nats)", "worst lead gap to bayes (nats) [upper 95 %]", "at lead (s)",
                      "calibration error (points)", "env-steps per CPU-second", "× bayes", "× bayes, wall time",
                      "gap ≤ 0.03", "× ≥ 100", "calibration ≤ 2"],
                     [[r["entrant"], f"{r['log_score']:.4f}", f"{r['max_lead_gap']:+.4f} [{r['max_lead_gap_upper']:+.4f}]",
                       f"{r['worst_lead_s']:g}", f"{r['calibration_error']:.2f}", f"{r['cpu_steps_per_second']:,.0f}",
                       f"{r['speed_ratio']:.1f}", f"{r['wall_speed_ratio']:.1f}", yes(r["gap_met"]), yes(r["speed_met"]),
                       yes(r["calibration_met"])] for r in sec["agents"]], right=range(1, 8))]
        if not sec["agents"]:
            lines.append("No shipped learned forecaster runs on this id.")
        out.append("\n\n".join(lines))
    rec = report.get("recorded")
    if rec:
        lines = [f"## {RECORDED}: horizons and calibration on measured seas ({rec['episodes']} episodes)",
                 markdown_table(
                     ["entrant", "log score (nats)", "usable horizon (s)", "calibration error (points)",
                      "Gullfaks: usable horizon (s)", "Gullfaks: calibration error (points)"],
                     [[r["entrant"], f"{r['log_score']:.4f}", horizon_text(r["usable_horizon_s"], r["usable_horizon_s_ci"]),
                       f"{r['calibration_error']:.2f}", horizon_text(r["gullfaks_usable_horizon_s"]),
                       f"{float(r['gullfaks_calibration_error']):.2f}"] for r in rec["rows"]], right=range(1, 6))]
        out.append("\n\n".join(lines))
    return "\n\n".join(out) + "\n"


def main(argv=None) -> int:
    as_ship_gym_process()
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=1000, help="episodes per run (default 1 000)")
    parser.add_argument("--matched-episodes", type=int, default=10_000,
                        help="episodes of the matched filter's check (default 10 000: at 1 000 the 95 %% interval of "
                             "its mean log score is wider than the 0.005-nat target)")
    parser.add_argument("--sections", nargs="*", default=["matched", "bound", "recorded"],
                        choices=["matched", "bound", "recorded"], help="which targets to measure")
    add_page_option(parser)
    args = parser.parse_args(argv)
    if min(args.episodes, args.matched_episodes) < 2:
        parser.error("--episodes and --matched-episodes must be at least 2 (the intervals need two episodes)")
    check_page_option(parser, args)
    data = {"meta": page_meta("forecast_targets.py", argv)}
    if "matched" in args.sections:
        data["matched"] = matched_section(args.matched_episodes)
    if "bound" in args.sections:
        data["bound"] = {env_id: bound_section(env_id, args.episodes) for env_id in BOUND_IDS}
    if "recorded" in args.sections:
        data["recorded"] = recorded_section(args.episodes)
    data = json_value(data)
    text = render_page(data)
    print(text)
    if args.page is not None:
        write_page(args.page, text, data)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
