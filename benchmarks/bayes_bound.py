"""The learned estimators against the Bayes bound: gap, interval and cost of every shipped agent.

    python benchmarks/bayes_bound.py                      # 1 000 episodes on the random, irregular and paper ids
    python benchmarks/bayes_bound.py --ids ShipPredictIrregular-v0 --episodes 200
    python benchmarks/bayes_bound.py --entrant runs/kalmannet-ShipEstimateRandomSea-v0   # a checkpoint too

On each id, ``bayes`` (its default particle count) and every shipped learned agent trained for the
id (plus the ``--entrant`` checkpoints) are scored by ``ship_gym.arena.evaluation.evaluate`` on the
same held-out episodes (seed 10 000 000), all with the same batch (``--num-envs``, default the
evaluation's 1 000 at a time), so that their throughputs are comparable. Per agent: parameters,
training wall time (from its checkpoint), position MSE with its 95 % interval, the gap to the
reference with its *paired* interval, its worst episode against the reference's on the same
episode (a filter that diverges on one episode in a thousand shows there), and its throughput
inside ``predict`` against the reference's on the same batch (each agent warmed up first). The reference is ``bayes`` on the random and irregular ids and
``kalman-matched`` (the Bayes-optimal filter there) on the paper-sea ids.

Targets: the best learned agent of an id within 0.1 dB of ``bayes`` (0.05 dB of kalman-matched on
the paper sea), meaning the paired interval of its gap reaches that bound; and its throughput at
least 100x that of ``bayes`` (on the random and irregular ids: the particle filter is what a
learned estimator should be cheaper than). Prints a markdown table per id and writes ``results/bayes_bound.json``;
``--page FILE`` also writes the tables as a page (``docs/benchmarks/bayes-bound.md``), the report as
JSON beside it.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import agents  # noqa: E402
from agents.networks import count_parameters  # noqa: E402
from ship_gym.threads import as_ship_gym_process  # noqa: E402
from ship_gym.arena.evaluation import EVAL_BATCH, evaluate  # noqa: E402
from ship_gym.arena.entrants import BAYES  # noqa: E402
from ship_gym.arena.leaderboard import references  # noqa: E402
from ship_gym.io import atomic_write  # noqa: E402
from harness import add_page_option, check_page_option, page_header, page_meta, write_page  # noqa: E402
from ship_gym.task import EVAL_SEED, task_of  # noqa: E402
from ship_gym.threads import one_thread  # noqa: E402

BOUND_IDS = ("ShipEstimateRandomSea-v0", "ShipPredictRandomSea-v0", "ShipEstimateIrregular-v0",
             "ShipPredictIrregular-v0", "ShipEstimate-v0", "ShipPredict-v0")
GAP_TARGET = {"paper": 0.05, "bound": 0.1}
SPEED_TARGET = 100.0


def reference_of(env_id: str) -> str:
    """The bound of an id: the last of the leaderboard's references, ``bayes`` where the sea is
    drawn per episode, the oracle kalman-matched (Bayes-optimal there) on the paper sea."""
    refs = references(task_of(env_id))
    if not refs:
        raise SystemExit(f"bayes_bound: {env_id} has no Bayes-optimal reference")
    return refs[-1]


def worst_episode_db(res, ref) -> float:
    """The largest per-episode gap, ``max_e 10 log10(mse_e / mse_ref,e)``: a filter that diverges on
    a rare episode shows here long before it moves the mean."""
    return float(10.0 * np.log10(np.max(np.asarray(res.episode_position_mse) / np.asarray(ref.episode_position_mse))))


def warm_up(est, n: int, steps: int = 3) -> None:
    """A few untimed steps on a batch of ``n``: the first torch calls of a process pay its lazy
    start-up (a few hundred ms here), which would otherwise count against whichever agent runs
    first (measured: 294 k steps/s first in the process, 490 k later, for the same network)."""
    obs = np.zeros((n, 1), dtype=np.float32)
    state = None
    for k in range(steps):
        _, state = est.predict(obs, state, np.full(n, k == 0))


def id_section(env_id: str, report: dict) -> str:
    """One id's table of a report: the reference's line, then a row per agent, best first."""
    entry = report["ids"][env_id]
    ref_name, rows = entry["reference"], entry["rows"]
    bound = GAP_TARGET["bound" if ref_name == BAYES else "paper"]
    lo, hi = entry["reference_mse_db_ci"]
    lines = [f"## {env_id}", "",
             f"{ref_name}: {entry['reference_mse_db']:.3f} dB [{lo:.3f}, {hi:.3f}], "
             f"{entry['reference_steps_per_second']:,.0f} steps/s in predict ({report['episodes']} episodes, "
             f"batch {entry['num_envs']}).", "",
             f"| agent | parameters | train (s) | position MSE (dB) | gap to {ref_name} (dB), paired | "
             f"worst episode (dB) | steps/s | x {ref_name} | gap <= {bound} | speed >= {SPEED_TARGET:.0f}x |",
             "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | --- | --- |"]
    for r in rows:
        (mlo, mhi), (glo, ghi) = r["position_mse_db_ci"], r["gap_db_ci"]
        lines.append(
            f"| {r['agent']} | {r['parameters'] or '-'} | {r['train_seconds'] or '-'} | {r['position_mse_db']:.3f} "
            f"[{mlo:.3f}, {mhi:.3f}] | {r['gap_db']:+.3f} [{glo:+.3f}, {ghi:+.3f}] | {r['worst_episode_db']:+.1f} | "
            f"{r['steps_per_second']:,.0f} | {r['speed_ratio']:,.1f} | {'met' if r['gap_met'] else 'not met'} | "
            f"{'-' if r['speed_met'] is None else 'met' if r['speed_met'] else 'not met'} |")
    return "\n".join(lines) + "\n"


def render_page(report: dict) -> str:
    """The page of a run's report (what ``results/bayes_bound.json`` and the page's data hold)."""
    about = (f"Every shipped learned agent against the Bayes bound on the same {report['episodes']} held-out "
             f"episodes (env seed {report['seed']:,}), each in the same batch as its reference, one thread, each "
             "agent warmed up by three untimed steps first. The reference is `bayes` (its default particle "
             "count) where the sea is drawn per episode and the Bayes-optimal `kalman-matched` on the paper sea. "
             "Per agent: its parameters, its training wall time (the whole command, from its checkpoint), its "
             "position MSE with the 95 % interval over episodes, the gap to the reference with its paired "
             "interval, the worst episode (the largest per-episode gap to the reference on the same episode: a "
             "filter that diverges once shows there first) and its throughput inside `predict` against the "
             f"reference's. Targets: the gap's paired interval reaching {GAP_TARGET['bound']} dB "
             f"({GAP_TARGET['paper']} dB to kalman-matched on the paper sea), and {SPEED_TARGET:.0f}x `bayes`'s "
             "throughput. The throughputs vary with the machine's load.")
    return page_header("Against the Bayes bound", report["meta"], about) + "\n".join(
        id_section(env_id, report) for env_id in report["ids"])


def main(argv=None) -> int:
    as_ship_gym_process()
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--ids", nargs="+", default=list(BOUND_IDS))
    p.add_argument("--episodes", type=int, default=1000)
    p.add_argument("--num-envs", type=int, default=None, help="batch of every run (default: evaluate's)")
    p.add_argument("--seed", type=int, default=EVAL_SEED)
    p.add_argument("--entrant", nargs="*", default=[], help="checkpoint stems to score beside the shipped agents")
    p.add_argument("--out", default=str(ROOT / "results"))
    add_page_option(p)
    args = p.parse_args(argv)
    check_page_option(p, args)
    if args.episodes < 2:
        p.error("--episodes must be at least 2 (an interval needs two episodes)")
    torch.set_num_threads(1)
    report = {"meta": page_meta("bayes_bound.py", argv), "episodes": args.episodes, "seed": args.seed, "ids": {}}
    for env_id in args.ids:
        ref_name = reference_of(env_id)
        kw = {"episodes": args.episodes, "seed": args.seed, "num_envs": args.num_envs, "oracle": False}
        with one_thread():
            ref = evaluate(ref_name, env_id, **kw)
        names = [n for n in agents.AGENT_NAMES if n.endswith("-" + env_id)]
        loaded = [agents.load_agent(n) for n in names]
        for stem in args.entrant:
            est = agents.load_agent(stem)
            if est.env_id == env_id:
                loaded.append(est)
        rows = []
        for est in loaded:
            with one_thread():
                warm_up(est, min(args.episodes, args.num_envs or EVAL_BATCH))
                res = evaluate(est, env_id, reference=ref, **kw)
            metrics = est.config.get("metrics", {})
            rows.append({
                "agent": est.name, "arch": est.config.get("arch"),
                "parameters": count_parameters(getattr(est, "net", None) or est.policy),  # a network, or an SB3 policy
                "train_seconds": metrics.get("total_seconds", metrics.get("train_seconds")),
                "position_mse_db": res.position_mse_db, "position_mse_db_ci": list(res.position_mse_db_ci),
                "gap_db": res.gap_db, "gap_db_ci": list(res.gap_db_ci),
                "steps_per_second": res.steps_per_second, "speed_ratio": res.steps_per_second / ref.steps_per_second,
                "worst_episode_db": worst_episode_db(res, ref),
            })
        rows.sort(key=lambda r: r["position_mse_db"])
        bound = GAP_TARGET["bound" if ref_name == BAYES else "paper"]
        for r in rows:
            r["gap_met"] = r["gap_db_ci"][0] <= bound
            r["speed_met"] = r["speed_ratio"] >= SPEED_TARGET if ref_name == BAYES else None  # paper sea: no target
        report["ids"][env_id] = {"reference": ref_name, "reference_mse_db": ref.position_mse_db,
                                 "reference_mse_db_ci": list(ref.position_mse_db_ci),
                                 "reference_steps_per_second": ref.steps_per_second, "num_envs": ref.num_envs, "rows": rows}
        print(id_section(env_id, report), flush=True)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write(out / "bayes_bound.json", json.dumps(report, indent=2) + "\n")
    if args.page is not None:
        write_page(args.page, render_page(report), report)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
