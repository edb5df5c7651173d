"""Sim-to-real: every entrant of the recorded ids, record by record, on the arena's evaluation episodes.

    python benchmarks/sim_to_real.py                 # 1 000 evaluation episodes per id
    python benchmarks/sim_to_real.py --episodes 200 --page docs/benchmarks/sim-to-real.md

The position MSE (dB, 95 % interval over episodes) of each entrant on all of an id's evaluation
episodes and on those of each record (Gullfaks C, Yura, WAT's sample sea), scored by
``ship_gym.arena.evaluate`` (the leaderboard's episodes: seed 10 000 000); each episode's record
is read from the same episodes' ``info["sea"]`` (``ship_gym.data.play_episodes``, the same seed and
batch). Entrants: the oracle (the known-input Kalman filter), ``bayes`` and the classical filters
(their sea model: the irregular sea's), the agents trained on the irregular sea (simulation)
and those trained on the recorded training windows. The recorded ids scored by position MSE (not the
forecast ones, which the log score ranks).

First, the records themselves, split by split (:func:`record_rows`): the hours of gap-free record,
the significant wave height ``Hm0 = 4 std(zeta)`` (each piece's mean removed), the peak period of
Welch's periodogram (segments of 256 s, Hann window, the pieces' periodograms averaged by their
length) and the admissible window starts of the recorded ids at their dt, with each record's share.

``--page FILE`` also writes the tables as a page, and their numbers as JSON beside it.
"""

from __future__ import annotations

import argparse

import numpy as np

from harness import add_page_option, check_page_option, page_header, page_meta, write_page
from ship_gym.threads import as_ship_gym_process
from ship_gym.arena.evaluation import EVAL_BATCH, evaluate
from ship_gym.arena.intervals import mse_db_interval
from ship_gym.data import play_episodes
from ship_gym.records import RECORDS, SPLITS, load_elevation, pieces, split_excitation
from ship_gym.registration import SIM_TO_REAL
from ship_gym.task import EVAL_SEED, task_of

CLASSICAL = ("kalman-matched", "bayes", "kalman-augmented", "lainiotis", "measurement")
WELCH_SECONDS = 256.0
"""Welch's segment length for the peak period."""


def peak_period(name: str, split: str, dt: float) -> float:
    """The peak period (s) of the record's pieces of ``split``: the argmax of Welch's periodogram
    (:data:`WELCH_SECONDS` segments), the pieces' averaged with their lengths as weights."""
    from scipy.signal import welch

    zeta = load_elevation(name)
    nperseg = int(round(WELCH_SECONDS / dt))
    total, weight, freqs = 0.0, 0, None
    for first, stop in pieces(name, split):
        if stop - first < nperseg:
            continue
        freqs, pxx = welch(zeta[first:stop] - zeta[first:stop].mean(), fs=1.0 / dt, nperseg=nperseg)
        total, weight = total + pxx * (stop - first), weight + (stop - first)
    if freqs is None:
        return float("nan")
    spectrum = total / weight
    return float(1.0 / freqs[1:][np.argmax(spectrum[1:])])


def record_rows(env_id: str) -> list[dict]:
    """Per record and split: hours, Hm0 (m), Tp (s) and the admissible window starts of ``env_id``."""
    task = task_of(env_id)
    out = []
    for split in SPLITS:
        starts = split_excitation(split, task.model.c, task.dt, task.episode_steps).record
        for index, rec in enumerate(RECORDS):
            zeta = load_elevation(rec.name)
            parts = [zeta[a:b] - zeta[a:b].mean() for a, b in pieces(rec.name, split)]
            samples = sum(p.size for p in parts)
            out.append({"split": split, "record": rec.name, "hours": samples * rec.dt / 3600.0,
                        "hm0": 4.0 * float(np.sqrt(np.sum([np.sum(p**2) for p in parts]) / samples)),
                        "tp": peak_period(rec.name, split, rec.dt), "window_starts": int(np.sum(starts == index)),
                        "share": float(np.mean(starts == index))})
    return out


def cell(x: np.ndarray) -> list[float]:
    """``[10 log10 mean(x), half the width of its 95 % interval]`` (dB)."""
    lo, hi = mse_db_interval(x)
    return [float(10 * np.log10(np.mean(x))), float((hi - lo) / 2)]


def id_table(env_id: str, episodes: int) -> dict:
    """Every entrant of ``env_id`` on ``episodes`` evaluation episodes: all, and record by record."""
    sim = next(s for s, real in SIM_TO_REAL.items() if real == env_id)
    entrants = list(CLASSICAL) + [f"{arch}-{sim}" for arch in ("kalmannet", "gru")] + \
        [f"{arch}-{env_id}" for arch in ("kalmannet", "gru")]
    record = play_episodes(env_id, episodes, seed=EVAL_SEED, num_envs=min(episodes, EVAL_BATCH)).seas[:, 0].astype(int)
    counts = np.bincount(record, minlength=len(RECORDS))
    rows = []
    for name in entrants:
        x = np.asarray(evaluate(name, env_id, episodes=episodes, oracle=False).episode_position_mse)
        trained = "simulation" if name.endswith(sim) else "records" if name.endswith(env_id) else "-"
        rows.append({"entrant": name, "trained_on": trained, "all": cell(x),
                     "records": [cell(x[record == r]) if counts[r] > 1 else None for r in range(len(RECORDS))]})
    return {"env_id": env_id, "episodes": episodes, "records": [r.name for r in RECORDS],
            "counts": [int(c) for c in counts], "rows": rows}


def _db(c) -> str:
    return "-" if c is None else f"{c[0]:.2f} ± {c[1]:.2f}"


def table_text(table: dict) -> str:
    """One id's table, Markdown."""
    head = ["entrant", "trained on", f"all ({table['episodes']})"] + \
        [f"{name} ({count})" for name, count in zip(table["records"], table["counts"])]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in table["rows"]:
        lines.append(f"| {r['entrant']} | {r['trained_on']} | {_db(r['all'])} | "
                     + " | ".join(_db(c) for c in r["records"]) + " |")
    return "\n".join(lines) + "\n"


def records_text(rows: list[dict]) -> str:
    lines = ["| split | record | hours | Hm0 (m) | Tp (s) | admissible window starts | share |",
             "|---|---|---:|---:|---:|---:|---:|"]
    lines += [f"| {r['split']} | {r['record']} | {r['hours']:.2f} | {r['hm0']:.2f} | {r['tp']:.1f} | "
              f"{r['window_starts']:,} | {100 * r['share']:.1f} % |" for r in rows]
    return "\n".join(lines) + "\n"


def render_page(data: dict) -> str:
    """The page of a run's data: the records, then a table per recorded id."""
    about = ("The recorded ids' seas, and every entrant on their evaluation episodes (the leaderboard's: "
             f"env seed {EVAL_SEED:,}), overall and record by record: position MSE in dB ± half its 95 % interval "
             "over episodes, the count of each record's episodes in brackets. \"trained on\": simulation (the "
             "irregular sea) or records (the recorded training windows). Overlapping windows share their sea, so "
             "these intervals, which take episodes as independent, understate the sampling variability of the sea.")
    parts = [page_header("Sim to real", data["meta"], about),
             "## The records\n\n"
             f"Per split: the hours of gap-free record, Hm0 = 4 std of the elevation (each piece's mean removed), "
             f"the peak period of Welch's periodogram ({WELCH_SECONDS:.0f}-s segments), and the admissible starts of "
             f"the {data['window_steps']}-step windows at dt = {data['dt']:g} s with each record's share.\n\n"
             + records_text(data["records"])]
    parts += [f"\n## {t['env_id']}\n\n" + table_text(t) for t in data["ids"]]
    return "".join(parts)


def main(argv=None) -> int:
    as_ship_gym_process()
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--episodes", type=int, default=1000, help="evaluation episodes per id (default 1000)")
    add_page_option(parser)
    args = parser.parse_args(argv)
    check_page_option(parser, args)
    if args.episodes < 2:
        parser.error("--episodes must be at least 2 (an interval needs two episodes)")
    ids = [real for real in SIM_TO_REAL.values() if not task_of(real).forecasts]  # scored by position MSE
    task = task_of(ids[0])
    data = {"meta": page_meta("sim_to_real.py", argv), "dt": task.dt, "window_steps": task.episode_steps,
            "records": record_rows(ids[0]), "ids": []}
    print(records_text(data["records"]))
    for env_id in ids:
        data["ids"].append(id_table(env_id, args.episodes))
        print(f"{env_id}: position MSE (dB)\n" + table_text(data["ids"][-1]), flush=True)
    if args.page is not None:
        write_page(args.page, render_page(data), data)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
