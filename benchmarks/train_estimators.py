"""Learned estimators against the Kalman baselines: the targets of the learned estimators.

    python benchmarks/train_estimators.py                 # score the shipped checkpoints
    python benchmarks/train_estimators.py --train         # retrain gru + kalmannet first (their shipped configs)
    python benchmarks/train_estimators.py --ids ShipEstimate-v0 --episodes 100

Every entrant -- each learned agent of the id and every baseline of ``baselines.BASELINE_NAMES`` --
is scored by ``ship_gym.arena.evaluation.evaluate`` on the same 100 held-out episodes (seed 10_000_000;
training and validation seeds stay below). Position MSE in dB; "gap" is against kalman-matched
(the clairvoyant filter on random and irregular seas). Targets checked:

* ShipEstimate-v0: best learned within 0.1 dB of kalman-matched, trained in <= 10 min;
* ShipPredict-v0: best learned within 0.2 dB of kalman-matched and >= 3 dB below kalman-mismatched;
* RandomSea / Irregular ids: best learned >= 3 dB below kalman-mismatched and below lainiotis and
  every other non-privileged filter.

Writes ``results/train_estimators.json`` and prints a markdown table.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import agents  # noqa: E402
from agents.checkpoints import read_config  # noqa: E402
from agents.training import SHIP_IDS, TrainConfig  # noqa: E402
from baselines import BASELINE_NAMES, FORECAST_BASELINE_NAMES  # noqa: E402
from ship_gym.threads import as_ship_gym_process  # noqa: E402
from ship_gym.arena.evaluation import evaluate  # noqa: E402
from ship_gym.task import EVAL_SEED  # noqa: E402

TRAINED_ARCHS = ("gru", "kalmannet")


def retrain(env_id: str, out: Path, log) -> list[str]:
    """Retrain the gru and kalmannet of ``env_id`` with their shipped configs; checkpoint paths."""
    paths = []
    for arch in TRAINED_ARCHS:
        name = f"{arch}-{env_id}"
        if name not in agents.AGENT_NAMES:
            continue
        shipped = read_config(agents.CHECKPOINT_DIR / name)["train_config"]
        fields = {f.name for f in dataclasses.fields(TrainConfig)}
        cfg = TrainConfig(**{k: v for k, v in shipped.items() if k in fields})
        cfg = dataclasses.replace(cfg, save=str(out / name), progress=False)
        agents.train(cfg, log=log)
        paths.append(str(out / name))
    return paths


def main(argv=None) -> int:
    as_ship_gym_process()
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--ids", nargs="+", default=list(SHIP_IDS))
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--seed", type=int, default=EVAL_SEED)
    p.add_argument("--train", action="store_true", help="retrain gru and kalmannet before scoring")
    p.add_argument("--out", default=str(ROOT / "results"))
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    report = {"episodes": args.episodes, "seed": args.seed, "ids": {}}
    lines = []
    for env_id in args.ids:
        learned = [n for n in agents.AGENT_NAMES if n.endswith("-" + env_id)]
        if args.train:
            trained = retrain(env_id, out / "checkpoints", log=lambda *a: print(*a, file=sys.stderr))
            learned = trained + [n for n in learned if not n.startswith(TRAINED_ARCHS)]
        rows = {}
        for name in (n for n in BASELINE_NAMES if n not in FORECAST_BASELINE_NAMES):  # position-scored ids
            res = evaluate(name, env_id, episodes=args.episodes,
                           seed=args.seed, oracle=False)
            rows[name] = {"position_mse_db": res.position_mse_db, "velocity_mse_db": res.velocity_mse_db,
                          "privileged": bool(res.privileged), "learned": False}
        for name in learned:
            est = agents.load_agent(name)
            t0 = time.perf_counter()
            res = evaluate(est, env_id, episodes=args.episodes, seed=args.seed, oracle=False)
            meta = est.config.get("metrics", {})
            rows[est.name] = {"position_mse_db": res.position_mse_db, "velocity_mse_db": res.velocity_mse_db,
                              "privileged": False, "learned": True, "eval_seconds": round(time.perf_counter() - t0, 1),
                              "train_seconds": meta.get("total_seconds", meta.get("train_seconds"))}
        matched = rows["kalman-matched"]["position_mse_db"]
        for r in rows.values():
            r["gap_db"] = r["position_mse_db"] - matched
        best_name = min((n for n, r in rows.items() if r["learned"]), key=lambda n: rows[n]["position_mse_db"], default=None)
        checks = {}
        if best_name is not None:
            best = rows[best_name]
            mism = rows["kalman-mismatched"]["position_mse_db"]
            nonpriv = {n: r["position_mse_db"] for n, r in rows.items()
                       if not r["learned"] and not r["privileged"] and n != "kalman-matched"}
            if env_id == "ShipEstimate-v0":
                checks["within 0.1 dB of kalman-matched"] = best["gap_db"] <= 0.1
                checks["trained in <= 600 s"] = (best.get("train_seconds") or 1e9) <= 600
            elif env_id == "ShipPredict-v0":
                checks["within 0.2 dB of kalman-matched"] = best["gap_db"] <= 0.2
                checks[">= 3 dB below kalman-mismatched"] = best["position_mse_db"] <= mism - 3
            else:
                checks[">= 3 dB below kalman-mismatched"] = best["position_mse_db"] <= mism - 3
                checks["below lainiotis"] = best["position_mse_db"] < rows["lainiotis"]["position_mse_db"]
                checks["below every non-privileged filter"] = all(best["position_mse_db"] < v for v in nonpriv.values())
        report["ids"][env_id] = {"rows": rows, "best_learned": best_name, "checks": checks}
        lines.append(f"\n#### {env_id}\n")
        lines.append("| entrant | position MSE (dB) | gap to kalman-matched (dB) | velocity MSE (dB) | train (s) |")
        lines.append("| --- | ---: | ---: | ---: | ---: |")
        for n, r in sorted(rows.items(), key=lambda kv: kv[1]["position_mse_db"]):
            tag = " (privileged)" if r["privileged"] else ""
            bold = "**" if n == best_name else ""
            vel = "" if "Predict" in env_id else f"{r['velocity_mse_db']:.2f}"
            lines.append(f"| {bold}{n}{bold}{tag} | {r['position_mse_db']:.3f} | {r['gap_db']:+.3f} | {vel} | "
                         f"{r.get('train_seconds') or ''} |")
        for c, ok in checks.items():
            lines.append(f"\n- target {c}: {'met' if ok else 'NOT met'}")
        print("\n".join(lines[-(len(rows) + 3 + len(checks)):]), flush=True)
    (out / "train_estimators.json").write_text(json.dumps(report, indent=2))
    (out / "train_estimators.md").write_text("\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
