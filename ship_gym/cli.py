"""The ``ship-gym`` command: leaderboard, evaluate, train, plot, bench and buoy analyze.

Every subcommand has ``--help``. Bad input (an unknown id, entrant or path) prints one line,
``ship-gym: error: ...``, and exits with status 2; long runs show a progress bar.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import sys
import time

from ship_gym.arena.sealed import DEFAULT_TIMEOUT, EntrantFailure
from ship_gym.task import EVAL_SEED, check_env_id, task_of

DEFAULT_OUT = "results"


class CliError(Exception):
    """A user error: printed as one line, exit status 2."""


def _check_ids(ids):
    return [check_env_id(env_id) for env_id in ids]


def cmd_leaderboard(args) -> int:
    from ship_gym.arena.leaderboard import FULL_EPISODES, QUICK_EPISODES, run_leaderboard, to_markdown, write_outputs

    ids = _check_ids(args.ids) if args.ids else None
    episodes = args.episodes or (QUICK_EPISODES if args.quick else FULL_EPISODES)
    command = "ship-gym " + " ".join(shlex.quote(a) for a in sys.argv[1:]) if sys.argv[0].endswith("ship-gym") else ""
    meta = {"episodes": episodes, "seed": args.seed,
            "command": command or f"ship-gym leaderboard --episodes {episodes} --seed {args.seed}",
            "eval_seed_default": EVAL_SEED}
    start = time.perf_counter()
    results = {}
    rows = run_leaderboard(ids=ids, extra=args.entrant, episodes=episodes, seed=args.seed,
                           progress=not args.no_progress, results=results, out_dir=args.out, meta=meta,
                           entrant_timeout=args.entrant_timeout)
    elapsed = time.perf_counter() - start
    meta["seconds"] = round(elapsed, 1)
    paths = write_outputs(rows, args.out, meta)
    if not args.no_figures:
        from ship_gym.arena.figures import leaderboard_figures

        paths.update(leaderboard_figures(rows, args.out, episodes=episodes, seed=args.seed,
                                         progress=not args.no_progress, ids=ids, results=results))
    print(to_markdown(rows))
    print(f"{len(rows)} runs in {elapsed:.1f} s; wrote " + ", ".join(sorted(paths.values())))
    return 1 if all(r.get("error") for r in rows) else 0


def cmd_evaluate(args) -> int:
    from ship_gym.arena.entrants import resolve_entrant
    from ship_gym.arena.evaluation import evaluate

    _check_ids([args.env])
    entrant = resolve_entrant(args.entrant, timeout=args.entrant_timeout)
    try:
        reason = entrant.skip_reason(task_of(args.env))
        if reason is not None:
            raise CliError(f"{entrant.name} does not run on {args.env}: {reason}")
        result = evaluate(entrant, args.env, episodes=args.episodes, seed=args.seed, oracle=not args.no_oracle)
    finally:
        entrant.close()
    if args.json:
        print(json.dumps(result.to_dict() if args.per_step else result.summary(), indent=2, default=float))
    else:
        for key, value in result.summary().items():
            print(f"{key:18s} {value}")
    return 0


def cmd_plot(args) -> int:
    from ship_gym.arena.figures import leaderboard_figures

    path = os.path.join(args.out, "leaderboard.json")
    rows = None
    if os.path.exists(path):
        with open(path) as f:
            rows = json.load(f)["rows"]
    paths = leaderboard_figures(rows, args.out, episodes=args.episodes, seed=args.seed, progress=True)
    print("wrote " + ", ".join(sorted(paths.values())))
    return 0


def cmd_bench(args) -> int:
    from ship_gym.arena.bench import run_all

    print(run_all(quick=args.quick))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="ship-gym", description="Learned estimators vs Kalman filters on wave-driven ship and buoy motion.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    p = sub.add_parser("leaderboard", help="rank every baseline and shipped agent on every id")
    p.add_argument("--quick", action="store_true", help=f"{20} episodes per run instead of 100")
    p.add_argument("--episodes", type=int, default=None, help="Monte Carlo episodes per run (default 100, the seed's protocol)")
    p.add_argument("--seed", type=int, default=EVAL_SEED, help="evaluation seed (training seeds stay below %(default)s)")
    p.add_argument("--ids", nargs="+", metavar="ID", help="ids to run (default: all)")
    p.add_argument("--entrant", action="append", default=[], metavar="SPEC",
                   help="add your estimator: [LABEL=]module:attribute or [LABEL=]path/to/checkpoint.pt (repeatable); "
                        "it runs sealed in a worker process that sees only observations")
    p.add_argument("--entrant-timeout", type=float, default=DEFAULT_TIMEOUT, metavar="SECONDS",
                   help="time limit of one run of a user entrant (its build and rollout on one id; default %(default)g)")
    p.add_argument("--out", default=DEFAULT_OUT, help="output directory (default %(default)s)")
    p.add_argument("--no-figures", action="store_true", help="tables only")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_leaderboard)

    p = sub.add_parser("evaluate", help="score one estimator on one id")
    p.add_argument("entrant", help="baseline name, shipped agent name, module:attribute or checkpoint path")
    p.add_argument("--entrant-timeout", type=float, default=DEFAULT_TIMEOUT, metavar="SECONDS",
                   help="time limit of a user entrant's run (default %(default)g)")
    p.add_argument("--env", required=True, metavar="ID", help="env id, e.g. ShipEstimate-v0")
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--seed", type=int, default=EVAL_SEED)
    p.add_argument("--no-oracle", action="store_true", help="skip the kalman-matched run behind gap_db")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.add_argument("--per-step", action="store_true", help="with --json: include the per-step curves")
    p.set_defaults(func=cmd_evaluate)

    try:
        from agents.training import add_train_parser
    except ImportError as exc:
        p = sub.add_parser("train", help="train a recurrent estimator (unavailable: agents failed to import)")
        p.set_defaults(func=lambda args, exc=exc: (_ for _ in ()).throw(CliError(f"agents unavailable: {exc}")))
    else:
        add_train_parser(sub)

    p = sub.add_parser("plot", help="draw the seed's Figs. 1-8 and the leaderboard chart")
    p.add_argument("--out", default=DEFAULT_OUT, help="directory with leaderboard.json; figures go there (default %(default)s)")
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--seed", type=int, default=EVAL_SEED)
    p.set_defaults(func=cmd_plot)

    p = sub.add_parser("bench", help="env, filter and evaluation throughput as ratios against their anchors")
    p.add_argument("--quick", action="store_true", help="shorter timings")
    p.set_defaults(func=cmd_bench)

    try:
        from ship_gym.buoy.cli import add_buoy_parser
    except ImportError:
        pass
    else:
        add_buoy_parser(sub)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        status = args.func(args)
    except (CliError, ValueError, FileNotFoundError, KeyError, EntrantFailure) as exc:
        message = exc.args[0] if isinstance(exc, KeyError) and exc.args else exc
        print(f"ship-gym: error: {message}", file=sys.stderr)
        return 2
    except SystemExit as exc:
        if isinstance(exc.code, str):  # a subcommand's one-line error
            message = exc.code if exc.code.startswith("ship-gym") else f"ship-gym: error: {exc.code}"
            print(message, file=sys.stderr)
            return 2
        raise
    return int(status or 0)


if __name__ == "__main__":
    raise SystemExit(main())
