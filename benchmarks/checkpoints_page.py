"""The shipped checkpoints as a page: what each one is and how it was trained, read from its JSON.

    python benchmarks/checkpoints_page.py --page docs/benchmarks/checkpoints.md
    python benchmarks/checkpoints_page.py --checkpoints runs/ --page my-checkpoints.md

One row per ``NAME.json`` of the directory (default ``agents/checkpoints``), sorted by name: the
architecture and id, the training seed, the size of the weights (``NAME.pt``), the command that
trained it, why training stopped, the training wall time (the whole command, data and teacher
included), and the validation score against its reference on the validation episodes:

* on the estimate and predict ids the position MSE (dB) against ``kalman-matched``'s on the same
  episodes;
* on the forecast ids (the checkpoint has ``lead_steps``) the mean log score of the paid forecasts
  (nats, higher is better) against the climatology's.

The command is the one the checkpoint records, or else ``ship-gym train ARCH ID`` with every field
of its training configuration that differs from today's default (the command that trains it
again). A field the checkpoint does not hold shows as "-". Below the table, the validation history
of each reward-only (RL) checkpoint: env steps, wall seconds and the validation position MSE.

Reads the JSON files only (no torch); the page is the same bytes for the same files, which
``tests/test_benchmark_pages.py`` checks against the checked-in page.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import shlex
import sys
from pathlib import Path

from harness import add_page_option, check_page_option, write_page

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from agents.config import RL_ARCHS, TrainConfig  # noqa: E402
from ship_gym.threads import as_ship_gym_process  # noqa: E402

CHECKPOINTS = ROOT / "agents" / "checkpoints"
SCRIPT = "benchmarks/checkpoints_page.py"
NOT_FLAGS = ("arch", "env_id", "env_kwargs", "progress", "save", "force")
"""TrainConfig fields that are no ``--flag`` of ``ship-gym train`` (positional, or not part of the run)."""


def flag_value(value) -> str:
    if isinstance(value, float):
        return f"{value:g}"
    return shlex.quote(str(value))


def train_command(meta: dict) -> str:
    """The command that trained a checkpoint: the recorded one, or else ``ship-gym train ARCH ID``
    and every field of its ``train_config`` that differs from :class:`TrainConfig`'s default, in
    the order of the fields ("-" without either)."""
    if meta.get("command"):
        return str(meta["command"])
    config = meta.get("train_config")
    if not isinstance(config, dict) or "arch" not in config or "env_id" not in config:
        return "-"
    defaults = TrainConfig()
    words = ["ship-gym", "train", config["arch"], config["env_id"]]
    for f in dataclasses.fields(TrainConfig):
        if f.name in NOT_FLAGS or f.name not in config:
            continue
        value = config[f.name]
        if value != getattr(defaults, f.name) and value is not None:
            words += ["--" + f.name.replace("_", "-"), flag_value(value)]
    return " ".join(words)


def _number(value, digits: int, unit: str = "") -> str:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return "-"
    return f"{value:.{digits}f}{unit}"


def validation_cells(metrics: dict) -> tuple[str, str]:
    """``(validation score, its reference)``: the log score in nats against the climatology's on a
    forecast id, the position MSE in dB against kalman-matched's otherwise; "-" where absent."""
    if "val_log_score" in metrics:
        return (_number(metrics["val_log_score"], 4, " nats"),
                "climatology " + _number(metrics.get("climatology_val_log_score"), 4, " nats"))
    score = metrics.get("val_position_mse_db", metrics.get("best_val_position_mse_db"))
    reference = metrics.get("kalman_matched_val_db")
    return _number(score, 3, " dB"), "-" if reference is None else "kalman-matched " + _number(reference, 3, " dB")


def lead_steps(meta: dict):
    kwargs = meta.get("net_kwargs") if isinstance(meta.get("net_kwargs"), dict) else {}
    return meta.get("lead_steps", kwargs.get("lead_steps"))


def cell(text) -> str:
    return "-" if text is None or text == "" else str(text).replace("|", "\\|")


def read_checkpoints(directory: Path) -> list[tuple[str, dict, int | None]]:
    """``(name, its JSON, bytes of its .pt or None)`` of every ``*.json`` in ``directory``, by name.
    A file that is not a JSON object stops the page with its name."""
    out = []
    for path in sorted(Path(directory).glob("*.json")):
        try:
            meta = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise SystemExit(f"checkpoints_page: {path} is not readable JSON ({exc})") from None
        if not isinstance(meta, dict):
            raise SystemExit(f"checkpoints_page: {path} holds no JSON object")
        weights = path.with_suffix(".pt")
        out.append((path.stem, meta, weights.stat().st_size if weights.is_file() else None))
    return out


COLUMNS = ("checkpoint", "id", "leads", "seed", "size (kB)", "training command", "stop", "train (s)",
           "validation", "reference (same episodes)")


def checkpoint_row(name: str, meta: dict, size: int | None) -> list[str]:
    metrics = meta.get("metrics") if isinstance(meta.get("metrics"), dict) else {}
    score, reference = validation_cells(metrics)
    seconds = metrics.get("total_seconds", metrics.get("train_seconds"))
    return [f"`{name}`", cell(meta.get("env_id")), cell(lead_steps(meta)), cell(meta.get("seed")),
            "-" if size is None else f"{size / 1000:.0f}", f"`{train_command(meta)}`", cell(metrics.get("stop_reason")),
            _number(seconds, 1), score, reference]


def history_section(name: str, history) -> list[str]:
    """A reward-only run's validation history: rows ``[env steps, wall seconds, position MSE dB]``."""
    rows = [h for h in history if isinstance(h, list) and len(h) == 3]
    if not rows:
        return []
    best = min(r[2] for r in rows)
    out = [f"### `{name}`", "", "| env steps | wall (s) | validation position MSE (dB) |", "| ---: | ---: | ---: |"]
    out += [f"| {steps:,} | {wall:.0f} | {mse:.3f}{' (best)' if mse == best else ''} |" for steps, wall, mse in rows]
    return out + [""]


def render_page(directory: Path = CHECKPOINTS, command: str = f"python {SCRIPT} --page docs/benchmarks/checkpoints.md") -> str:
    """The page of the checkpoints in ``directory``, its header naming ``command``."""
    found = read_checkpoints(directory)
    lines = ["# Shipped checkpoints", "",
             f"*Written by `{command}` from each checkpoint's JSON; do not edit: run it again.* The training "
             "wall time is the whole command (its data, and a teacher's rollout, included) on the machine it ran "
             "on; the validation score is the best one of the run, on the validation episodes (env seed "
             "9 000 000), beside its reference on the same episodes: the position MSE against kalman-matched's, "
             "or on a forecast id the mean log score of the paid forecasts against the climatology's. \"leads\" "
             "is a forecast checkpoint's longest lead in steps; \"-\": the checkpoint does not record the field.",
             "", "| " + " | ".join(COLUMNS) + " |",
             "|" + "|".join("---:" if c in ("leads", "seed", "size (kB)", "train (s)") else "---" for c in COLUMNS) + "|"]
    lines += ["| " + " | ".join(checkpoint_row(name, meta, size)) + " |" for name, meta, size in found]
    total = sum(size or 0 for _, _, size in found)
    lines += ["", f"{len(found)} checkpoints, {total / 1e6:.2f} MB of weights.", ""]
    histories = [history_section(name, meta.get("history") or []) for name, meta, _ in found
                 if meta.get("arch") in RL_ARCHS]
    if any(histories):
        lines += ["## Validation history of the reward-only runs", "",
                  "Every evaluation of the deterministic policy during training, on the validation episodes; the "
                  "best one is the checkpoint.", ""]
        for section in histories:
            lines += section
    return "\n".join(lines).rstrip("\n") + "\n"


def main(argv=None) -> int:
    as_ship_gym_process()
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoints", metavar="DIR", default=None,
                        help="the directory of the checkpoints' JSON files (default agents/checkpoints)")
    add_page_option(parser)
    args = parser.parse_args(argv)
    check_page_option(parser, args)
    directory = Path(args.checkpoints) if args.checkpoints is not None else CHECKPOINTS
    if not directory.is_dir():
        parser.error(f"--checkpoints {directory} is not a directory")
    words = list(sys.argv[1:] if argv is None else argv)
    text = render_page(directory, " ".join(["python", SCRIPT, *map(shlex.quote, words)]))
    if args.page is None:
        print(text, end="")
    else:
        write_page(args.page, text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
