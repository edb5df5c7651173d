"""The ``ship-gym`` command: leaderboard, evaluate, train, sweep, plot, report and buoy analyze.

Every subcommand has ``--help``. Bad input (an unknown id, entrant or path) prints one line,
``ship-gym: error: ...``, and exits with status 2; long runs show a progress bar.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shlex
import signal
import sys
import threading
import time

# What --help needs and nothing more: torch, matplotlib, scipy and the simulators are imported by
# the command that runs (``ship-gym --help`` answers in a fraction of a second).
from ship_gym.arena.leaderboard import FULL_EPISODES, QUICK_EPISODES
from ship_gym.arena.sealed import DEFAULT_TIMEOUT, EntrantFailure
from ship_gym.arena.seeding import MAX_SEED
from ship_gym.errors import UserInputError
from ship_gym.io import check_output_dir
from ship_gym.registration import FORECAST_ENV_IDS
from ship_gym.task import EVAL_SEED
from ship_gym.threads import as_ship_gym_process

DEFAULT_OUT = "results"
DEFAULT_SWEEP_OUT = os.path.join(DEFAULT_OUT, "sweep")
MAX_EPISODES = 1_000_000


class CliError(UserInputError):
    """A user error of the command line: printed as one line, exit status 2."""


class _Parser(argparse.ArgumentParser):
    """argparse with bad arguments said in one line, ``ship-gym: error: ...``, exit status 2."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message}\n")


def _int_in(low: int, high: int):
    """An argparse type: an integer in [low, high]."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f"{value} is outside [{low:,}, {high:,}]")
        return value
    parse.__name__ = "integer"
    return parse


def _positive_seconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (value > 0 and math.isfinite(value)):
        raise argparse.ArgumentTypeError(f"{text} is not a positive number of seconds")
    return value


def _check_ids(ids, label: str = "--ids"):
    """``ids`` if each is a ship-gym id and none is named twice (a run per row, not two)."""
    from ship_gym.task import check_env_id

    ids = [check_env_id(env_id) for env_id in ids]
    twice = [env_id for i, env_id in enumerate(ids) if env_id in ids[:i]]
    if twice:
        raise CliError(f"{label} names {', '.join(dict.fromkeys(twice))} more than once")
    return ids


def _require_ray(what: str) -> None:
    """CliError naming the extra when Ray is not installed (Ray is imported by the command that runs it)."""
    from ship_gym.arena.ray_backend import require_ray

    try:
        require_ray(what)
    except ImportError as exc:
        raise CliError(str(exc)) from None


def _command_line() -> str:
    """The command as typed, when it ran as ``ship-gym`` (else empty)."""
    return "ship-gym " + " ".join(shlex.quote(a) for a in sys.argv[1:]) if sys.argv[0].endswith("ship-gym") else ""


def _check_sandbox(entrants) -> None:
    """The sandbox's own error where a sealed, sandboxed entrant would need it and it is missing."""
    if any(entrant.sealed and entrant.sandboxed for entrant in entrants):
        from ship_gym.arena.sandbox import check_available

        check_available()


def _entrant_spec(spec: str, what: str) -> str:
    """``spec`` unless it is empty or its LABEL= is (CliError naming ``what``, the argument)."""
    if not spec.strip():
        raise CliError(f"{what} {spec!r} is empty: name a baseline, a shipped agent, [LABEL=]module:attribute "
                       "or [LABEL=]path/to/checkpoint.pt")
    if spec.startswith("="):
        raise CliError(f"{what} {spec} has an empty LABEL before '=': name it LABEL={spec[1:]}, or drop the '='")
    return spec


def _load_entrants(specs, timeout: float, sandboxed: bool, out: str) -> list:
    """Each ``--entrant`` resolved and loaded before anything runs (a module in its sealed worker,
    sandboxed as its runs will be and with ``out`` hidden; of a checkpoint its config and the hash
    of its weights, without torch): one that cannot load, two of one name, one that declares no id
    are one line, and nothing is written. Returns the entrants, their declarations kept for the
    leaderboard's plan."""
    from ship_gym.arena.entrants import check_unique_names, resolve_entrant
    from ship_gym.arena.leaderboard import seal_entrants
    from ship_gym.arena.sealed import checkpoint_stem

    entrants = [resolve_entrant(_entrant_spec(spec, "--entrant"), timeout=timeout, sandboxed=sandboxed)
                for spec in specs]
    check_unique_names(entrants)
    modules = []
    for spec, entrant in zip(specs, entrants):
        if entrant.sealed and checkpoint_stem(entrant.spec) is not None:  # its weights must be the ones it names
            from agents.checkpoints import read_weights

            read_weights(entrant.spec)
        elif entrant.sealed:
            modules.append((spec, entrant))
    _check_sandbox(entrant for _, entrant in modules)
    seal_entrants(entrants, out if os.path.isdir(out) else None)
    for spec, entrant in modules:
        try:
            declared = entrant.declared()
        except EntrantFailure as exc:
            raise CliError(f"--entrant {spec} cannot load: {exc}") from None
        finally:
            entrant.close()
        if declared.get("env_ids") == []:
            raise CliError(f"--entrant {spec} declares env_ids empty: it runs on no id")
    return entrants


def cmd_leaderboard(args) -> int:
    ids = _check_ids(args.ids) if args.ids else None
    check_output_dir(args.out, "--out")
    if args.address is not None and args.backend != "ray":
        raise CliError("--address needs --backend ray")
    if args.jobs is not None and args.backend == "ray":
        raise CliError("--jobs is for the local backend (Ray places the runs on its cluster's CPUs)")
    if args.backend == "ray":
        _require_ray("--backend ray")
    users = _load_entrants(args.entrant, args.entrant_timeout, not args.unsandboxed, args.out)
    from ship_gym.threads import usable_cpus

    jobs = args.jobs if args.jobs is not None else usable_cpus()
    from ship_gym.arena.entrants import default_entrants
    from ship_gym.arena.leaderboard import default_ids, run_leaderboard, to_markdown, write_outputs
    from ship_gym.arena.report import versions, write_index

    if ids is None:  # every id; a quick look: the simulated seas (the recorded ones by --ids)
        ids = list(default_ids(recorded=not args.quick))
    episodes = args.episodes if args.episodes is not None else QUICK_EPISODES if args.quick else FULL_EPISODES
    command = _command_line()
    public = args.seed if args.seed is not None else None if args.entrant else EVAL_SEED  # None: a secret seed
    seed_flag = f" --seed {public}" if public is not None else ""
    meta = {"episodes": episodes,
            "command": command or f"ship-gym leaderboard --episodes {episodes}{seed_flag}",
            "eval_seed_default": EVAL_SEED, "versions": versions()}
    start = time.perf_counter()
    results = {}
    rows = run_leaderboard(ids=ids, entrants=default_entrants() + users, episodes=episodes, seed=args.seed,
                           progress=not args.no_progress, results=results, out_dir=args.out, meta=meta,
                           backend=args.backend, address=args.address, jobs=jobs)
    elapsed = time.perf_counter() - start
    meta["seconds"] = round(elapsed, 1)
    paths = write_outputs(rows, args.out, meta)
    drawn = {}
    if not args.no_figures:  # after the runs, from the seed they ran on (meta's: a secret one is known by now)
        from ship_gym.arena.figures import leaderboard_chart, leaderboard_figures

        if args.quick:  # a quick look: the charts; the seed's Figs. 1-8 (its protocol is 100 runs) by ship-gym plot
            from ship_gym.arena.forecast_figures import forecast_figures

            drawn = forecast_figures(rows, args.out, results)
            if any(r["env_id"] not in FORECAST_ENV_IDS for r in rows):
                drawn["chart"] = leaderboard_chart(rows, os.path.join(args.out, "leaderboard_mse.png"))
        else:
            drawn = leaderboard_figures(rows, args.out, episodes, meta["seed"], progress=not args.no_progress, ids=ids,
                                        results=results)
    paths.update(drawn, page=write_index(rows, args.out, meta, drawn))
    print(to_markdown(rows))
    print(f"{len(rows)} runs in {elapsed:.1f} s; wrote " + ", ".join(sorted(paths.values())))
    return 1 if all(r.get("error") for r in rows) else 0


def cmd_evaluate(args) -> int:
    _check_ids([args.env])
    from ship_gym.arena.entrants import resolve_entrant
    from ship_gym.arena.evaluation import evaluate
    from ship_gym.io import json_value
    from ship_gym.task import task_of

    from ship_gym.arena.seeding import EvaluationSeed

    entrant = resolve_entrant(_entrant_spec(args.entrant, "the entrant"), timeout=args.entrant_timeout,
                              sandboxed=not args.unsandboxed)
    _check_sandbox([entrant])
    user_code = entrant.kind == "user"
    chosen = EvaluationSeed.choose(args.seed, user_code)
    seal = chosen.meta(user_code, entrant.sandboxed, revealed=False).get("seal")
    if chosen.secret:
        print(chosen.committed_line(), file=sys.stderr)
    elif seal:
        print(f"ship-gym: {seal}", file=sys.stderr)
    try:
        reason = entrant.skip_reason(task_of(args.env))
        if reason is not None:
            raise CliError(f"{entrant.name} does not run on {args.env}: {reason}")
        result = evaluate(entrant, args.env, episodes=args.episodes, seed=chosen.value, oracle=not args.no_oracle)
    finally:
        entrant.close()
    if chosen.secret:
        print(chosen.revealed_line(), file=sys.stderr)
    if args.json:
        print(json.dumps(json_value(result.to_dict() if args.per_step else result.summary()), indent=2, allow_nan=False))
    else:
        from ship_gym.arena.leaderboard import summary_lines

        print("\n".join(summary_lines(result.summary())))
    return 0


def cmd_plot(args) -> int:
    path = os.path.join(args.out, "leaderboard.json")
    if not os.path.isfile(path):
        raise CliError(f"no leaderboard at {path}: run ship-gym leaderboard --out {args.out} first")
    from ship_gym.arena.report import read_leaderboard

    rows, meta = read_leaderboard(path)
    check_output_dir(args.out, "--out")
    from ship_gym.arena.figures import leaderboard_figures

    episodes = args.episodes if args.episodes is not None else int(meta.get("episodes", FULL_EPISODES))
    seed = args.seed if args.seed is not None else int(meta.get("seed", EVAL_SEED))
    ids = list(dict.fromkeys(r["env_id"] for r in rows))
    from ship_gym.arena.report import write_index

    paths = leaderboard_figures(rows, args.out, episodes=episodes, seed=seed, progress=True, ids=ids)
    paths["page"] = write_index(rows, args.out, meta, paths)
    print("wrote " + ", ".join(sorted(paths.values())))
    return 0


def cmd_report(args) -> int:
    check_output_dir(args.docs, "--docs")
    from ship_gym.arena.pages import write_pages

    print("wrote " + ", ".join(write_pages(args.results, args.docs, readme=args.readme)))
    return 0


def cmd_train(args) -> int:
    from agents.training import run_train

    return run_train(args)


def cmd_sweep(args) -> int:
    _require_ray("sweep")
    from ship_gym.arena.sweep import run_sweep, to_markdown

    outcome = run_sweep(args.config, args.out, resume=args.resume, address=args.address,
                        progress=not args.no_progress, command=_command_line())
    if outcome.interrupted:
        print(f"ship-gym: sweep interrupted with {outcome.done} of {outcome.trials} trials done; continue it with "
              f"ship-gym sweep {shlex.quote(args.config)} --out {shlex.quote(args.out)} --resume", file=sys.stderr)
        return 130
    print(to_markdown(outcome.config, outcome.rows))
    print(f"{outcome.trials} trials in {outcome.seconds:.1f} s; wrote " + ", ".join(sorted(outcome.paths.values())))
    return 1 if all(r.get("error") for r in outcome.rows) else 0


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="ship-gym", description="Learned estimators vs Kalman filters on wave-driven ship and buoy motion.")
    from ship_gym import __version__

    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    p = sub.add_parser("leaderboard", help="rank every baseline and shipped agent on every id")
    p.add_argument("--quick", action="store_true",
                   help=f"a quick look: {QUICK_EPISODES} episodes per run instead of {FULL_EPISODES}, on the simulated "
                        "seas' ids (with no --ids); the tables, the chart and the page, without the seed's Figs. 1-8 "
                        "(ship-gym plot draws them)")
    p.add_argument("--episodes", type=_int_in(1, MAX_EPISODES), default=None, metavar="N",
                   help=f"Monte Carlo episodes per run (default {FULL_EPISODES}, the seed's protocol)")
    p.add_argument("--seed", type=_int_in(0, MAX_SEED), default=None,
                   help=f"evaluation seed (default {EVAL_SEED}, the public one; with --entrant a secret seed drawn "
                        f"for the run, committed to at its start and revealed at its end; a given seed makes a run "
                        f"with user entrants 'not tamper-proof'; training seeds stay below {EVAL_SEED})")
    p.add_argument("--ids", nargs="+", metavar="ID", help="ids to run (default: all)")
    p.add_argument("--entrant", action="append", default=[], metavar="SPEC",
                   help="add your estimator: [LABEL=]module:attribute or [LABEL=]path/to/checkpoint.pt (repeatable); "
                        "it runs sealed in a worker process that sees only observations")
    p.add_argument("--entrant-timeout", type=_positive_seconds, default=DEFAULT_TIMEOUT, metavar="SECONDS",
                   help="time limit of one run of a user entrant (its build and rollout on one id; default %(default)g)")
    p.add_argument("--unsandboxed", action="store_true",
                   help="run user entrants without the bubblewrap sandbox (where it is missing); the tables say so")
    p.add_argument("--out", default=DEFAULT_OUT, help="output directory (default %(default)s)")
    p.add_argument("--no-figures", action="store_true", help="tables only")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--backend", choices=("local", "ray"), default="local",
                   help="run the runs here (default) or as Ray tasks, batches of a large --episodes too "
                        "(the same tables; needs pip install 'ship-gym[ray]')")
    p.add_argument("--address", default=None, metavar="ADDRESS",
                   help="with --backend ray: the Ray cluster (default: $RAY_ADDRESS, else a local Ray on this "
                        "machine's cores for the command's duration)")
    p.add_argument("--jobs", type=_int_in(1, 1024), default=None, metavar="N",
                   help="local backend: runs at once, in N worker processes (default: this machine's usable "
                        "CPUs; 1 = in this process). The same tables but for the timing columns")
    p.set_defaults(func=cmd_leaderboard)

    p = sub.add_parser("evaluate", help="score one estimator on one id")
    p.add_argument("entrant", help="baseline name, shipped agent name, module:attribute or checkpoint path")
    p.add_argument("--entrant-timeout", type=_positive_seconds, default=DEFAULT_TIMEOUT, metavar="SECONDS",
                   help="time limit of a user entrant's run (default %(default)g)")
    p.add_argument("--env", required=True, metavar="ID", help="env id, e.g. ShipEstimate-v0")
    p.add_argument("--episodes", type=_int_in(1, MAX_EPISODES), default=FULL_EPISODES, metavar="N",
                   help="Monte Carlo episodes (default %(default)s)")
    p.add_argument("--seed", type=_int_in(0, MAX_SEED), default=None,
                   help=f"evaluation seed (default {EVAL_SEED}; for module:attribute or a checkpoint path a secret "
                        "seed drawn for the run, committed to at its start and revealed at its end)")
    p.add_argument("--unsandboxed", action="store_true",
                   help="run a user entrant without the bubblewrap sandbox (where it is missing)")
    p.add_argument("--no-oracle", action="store_true", help="skip the kalman-matched run behind gap_db")
    p.add_argument("--json", action="store_true", help="print strict JSON (null for an undefined number, \"inf\"/\"-inf\" for infinities)")
    p.add_argument("--per-step", action="store_true", help="with --json: include the per-step curves")
    p.set_defaults(func=cmd_evaluate)

    from agents.config import add_train_parser

    add_train_parser(sub).set_defaults(func=cmd_train)

    p = sub.add_parser("sweep", help="a hyperparameter search over the train arguments on Ray Tune",
                       description="Train every trial of a TOML search (grid and random, ASHA optional) on Ray "
                                   "Tune, score each on the held-out evaluation episodes and write OUT/sweep.md, "
                                   "OUT/sweep.csv and the best checkpoint of each (arch, id) as "
                                   "OUT/best/ARCH-ENV_ID.pt/.json (rank it with ship-gym leaderboard --entrant "
                                   "LABEL=OUT/best/ARCH-ENV_ID). Needs pip install 'ship-gym[ray]'; the format: docs/ray.md.")
    p.add_argument("config", metavar="CONFIG.toml", help="the search")
    p.add_argument("--out", default=DEFAULT_SWEEP_OUT, help="output directory; the Tune experiment is OUT/trials "
                                                              "(default %(default)s)")
    p.add_argument("--resume", action="store_true", help="continue the interrupted sweep in --out")
    p.add_argument("--address", default=None, metavar="ADDRESS",
                   help="the Ray cluster (default: $RAY_ADDRESS, else a local Ray on this machine's cores)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_sweep)

    p = sub.add_parser("plot", help="draw the seed's Figs. 1-8 and the leaderboard chart from a leaderboard.json")
    p.add_argument("--out", default=DEFAULT_OUT, help="directory with leaderboard.json; figures go there (default %(default)s)")
    p.add_argument("--episodes", type=_int_in(1, MAX_EPISODES), default=None, metavar="N",
                   help="episodes of the figures' runs (default: the leaderboard's)")
    p.add_argument("--seed", type=_int_in(0, MAX_SEED), default=None, help="their seed (default: the leaderboard's)")
    p.set_defaults(func=cmd_plot)

    p = sub.add_parser("report", help="write the documentation's results pages from a leaderboard run",
                       description="Write the Markdown pages of RESULTS_DIR/leaderboard.json into --docs: the "
                                   "verdict, the chart, the tables per id, the Bayes-bound and sim-to-real tables, the "
                                   "command and versions (and a copy of the source JSON and the chart).")
    p.add_argument("results", metavar="RESULTS_DIR", help="the --out of a ship-gym leaderboard run")
    p.add_argument("--docs", required=True, metavar="DIR", help="where the pages go, e.g. docs/results")
    p.add_argument("--readme", default=None, metavar="FILE",
                   help="also rewrite FILE's verdict block (between its begin and end markers), e.g. README.md")
    p.set_defaults(func=cmd_report)

    try:
        from ship_gym.buoy.cli import add_buoy_parser
    except ImportError:
        pass
    else:
        add_buoy_parser(sub)
    return parser


def _terminated(signum, frame):
    raise KeyboardInterrupt(f"signal {signal.Signals(signum).name}")


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    as_ship_gym_process()  # its libraries and its workers' run one thread each
    # SIGTERM (a scheduler's stop, `kill`) ends a run as Ctrl-C does: the finished rows are kept
    in_main_thread = threading.current_thread() is threading.main_thread()  # where signal handlers may be set
    previous = signal.signal(signal.SIGTERM, _terminated) if in_main_thread else None
    try:
        status = args.func(args)
    except KeyboardInterrupt:
        print("ship-gym: interrupted", file=sys.stderr)
        return 130
    except UserInputError as exc:  # bad input; any other exception is a bug and stays a traceback
        print(f"ship-gym: error: {exc}", file=sys.stderr)
        return 2
    except SystemExit as exc:
        if isinstance(exc.code, str):  # a subcommand's one-line error
            message = exc.code if exc.code.startswith("ship-gym") else f"ship-gym: error: {exc.code}"
            print(message, file=sys.stderr)
            return 2
        raise
    finally:
        if in_main_thread:
            signal.signal(signal.SIGTERM, previous)
    return int(status or 0)


if __name__ == "__main__":
    raise SystemExit(main())
