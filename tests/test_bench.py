"""The benchmark scripts (``benchmarks/``) on tiny sizes: the table's layout and the same-model filterpy anchors.

Timings are printed by the scripts, never asserted here (shared, noisy machines). The leaderboard
subprocess is not run; its row is built from a trivial command instead. The scripts are not a
package: they import each other from their directory, which is put on the path here as
``python benchmarks/<script>.py`` puts it.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

import numpy as np
import pytest

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"
sys.path.insert(0, str(BENCHMARKS))

import env_throughput  # noqa: E402
import filter_throughput  # noqa: E402
import harness  # noqa: E402
import random_numbers  # noqa: E402
import run_all  # noqa: E402
import scaling  # noqa: E402
from harness import ANCHOR_ID, BenchRow  # noqa: E402

N_ENVS, STEPS = 4, 20


@pytest.fixture(scope="module")
def filter_rows():
    return filter_throughput.filter_rows(n_envs=N_ENVS, steps=STEPS, n_filterpy=N_ENVS, repeats=1)


@pytest.mark.parametrize("env_id", filter_throughput.FILTER_IDS)
def test_filterpy_anchor_is_the_same_filter(env_id):
    ep = filter_throughput.record_episodes(env_id, N_ENVS, STEPS)
    assert ep.zs.shape == (STEPS, N_ENVS, 1)
    if ep.task.sea_kind != "paper":  # one model per episode, and they differ
        assert ep.model.F.shape[0] == N_ENVS and not np.allclose(ep.model.F[0], ep.model.F[1])
    cmp, seconds = filter_throughput.compare_with_filterpy(ep, N_ENVS, repeats=1, filterpy_repeats=1)
    assert cmp.max_abs_diff < 1e-9
    assert cmp.n_filterpy == N_ENVS and cmp.steps == STEPS and seconds > 0
    assert cmp.dim_x == (26 if "Irregular" in env_id else 8)


def test_filterpy_anchor_sees_a_wrong_model():
    """The comparison is not vacuous: filterpy on another episode's models disagrees."""
    ep = filter_throughput.record_episodes("ShipEstimateRandomSea-v0", N_ENVS, STEPS)
    _, ours = filter_throughput.time_estimator(bench_matched(ep), ep, repeats=1)
    wrong = ep.subset(N_ENVS)
    wrong = type(wrong)(wrong.F[::-1], wrong.H, wrong.Q, wrong.R, wrong.m0[::-1], wrong.P0)
    _, ref = filter_throughput.filterpy_loop(wrong, ep.zs)
    assert np.max(np.abs(ours - ref)) > 1e-3


def bench_matched(ep):
    from baselines import make_baseline

    return make_baseline("kalman-matched", ep.task)


def lines_of(table: str) -> list[str]:
    """The rows' lines of a table: all but the title, the column header, its rule and section lines."""
    lines = table.splitlines()
    assert lines[0].startswith("benchmarks/run_all.py")
    assert lines[1].startswith("measured [unit]") and set(lines[2]) <= {"-", " "}
    return [ln for ln in lines[3:] if not ln.startswith("-- ")]


def all_rows(filter_rows) -> list[BenchRow]:
    envs = env_throughput.env_rows(env_throughput.paired_env_rates(["ShipEstimate-v0"], 30, N_ENVS, 3, 1), N_ENVS)
    envs += env_throughput.vector_env_breakdown("ShipEstimate-v0", N_ENVS, repeats=1)
    envs += random_numbers.random_number_rows(n=1024, repeats=1, rounds=1)
    wall, cpu, proc = run_all.time_command([sys.executable, "-c", "sum(range(10**6))"])
    assert proc.returncode == 0 and wall > 0 and cpu > 0
    runs = [run_all.command_row("ship-gym leaderboard --quick", wall, cpu, 0, "65 runs x 20 episodes"),
            run_all.command_row("ship-gym leaderboard", 75.0, 120.0, 1, "no leaderboard.json written")]
    return envs + filter_rows + runs


def test_every_line_has_value_anchor_ratio(filter_rows):
    rows = all_rows(filter_rows)
    table = harness.format_table(rows, run_all.table_title(quick=True))
    lines = lines_of(table)
    assert len(lines) == len(rows)
    sections = [ln[3:] for ln in table.splitlines() if ln.startswith("-- ")]
    assert sections == ["environments", "random numbers", "filters", "evaluation"]
    for row, line in zip(rows, lines):
        cells = re.split(r"\s{2,}", line.strip())
        assert cells == list(harness.row_cells(row))
        measured, value, anchor, anchor_value, ratio, target, result = cells
        assert measured.endswith(f"[{row.unit}]") and anchor == row.anchor and row.anchor_value > 0
        assert re.fullmatch(r"[\d,]+(\.\d)?", value) and re.fullmatch(r"[\d,]+(\.\d)?", anchor_value)
        assert re.fullmatch(r"[\d,]+(\.\d+)?x", ratio)
        if row.target is None:
            assert (target, result) == ("-", "-")
        else:
            assert re.fullmatch(r"(>=|<=) [\d.]+x", target) and result in ("met", "not met")
    assert "FAILED with exit status 1" in lines[-1] and lines[-1].split()[-2:] == ["-", "-"]  # no target


def test_targets_and_anchors(filter_rows):
    matched = [f for f in filter_rows if f.measured.startswith("kalman-matched")]
    assert len(matched) == len(filter_throughput.FILTER_IDS)
    for f in matched:
        assert f.target is None and "filterpy KalmanFilter loop, same model and measurements" in f.anchor
        diff = float(re.search(r"max \|x - x_filterpy\| ([0-9.e+-]+)", f.anchor).group(1))
        assert diff < 1e-9
    (lain,) = [f for f in filter_rows if f.measured.startswith("lainiotis, ShipEstimateRandomSea-v0")]
    assert lain.target is None and lain.anchor.startswith("kalman-matched (clairvoyant), same episodes")
    clair = next(f for f in matched if "ShipEstimateRandomSea-v0" in f.measured)
    assert lain.anchor_value == clair.value
    # the targets hold at 4096 envs
    big = filter_throughput.FilterComparison("ShipEstimate-v0", "paper", 8, harness.VECTOR_ENVS, 128, 200, 5e7, 4e4,
                                             1e-14).row()
    assert big.target == (">=", 1000.0) and big.met and big.anchor_value == 4e4 and "128 envs" in big.anchor
    envs = env_throughput.env_rows({"ShipEstimate-v0": (2e5, 1.6e7, 1e5, 2e7)})
    assert [f.target for f in envs] == [(">=", 1.0), (">=", 0.9)] and [f.met for f in envs] == [True, False]
    assert BenchRow("s", "m", "s", 5.0, "budget", 10.0, ("<=", 1.0)).met
    assert not BenchRow("s", "m", "s", 11.0, "budget", 10.0, ("<=", 1.0)).met
    assert BenchRow("s", "m", "x/s", 3.0, "a", 2.0, (">=", 1.5)).met
    assert BenchRow("s", "m", "x/s", 3.0, "a", 2.0).met is None


def test_each_id_is_divided_by_the_anchor_timed_beside_it(monkeypatch):
    """CartPole runs just before each of an id's timings, and the id's line divides by the best of
    those: a machine that is slow while one id runs is slow for its anchor too. Here every id runs
    2x CartPole, and the machine runs at half speed while the second id is timed."""
    calls = []

    def timing(kind):
        def rate(env_id, *args):
            calls.append((kind, env_id))
            speed = 1.0 if len(calls) <= 4 else 0.5  # each id's four timings: its own two, its anchor's two
            return {"one": 10.0, "vec": 100.0}[kind] * (1.0 if env_id == ANCHOR_ID else 2.0) * speed
        return rate

    monkeypatch.setattr(env_throughput, "single_env_rate", timing("one"))
    monkeypatch.setattr(env_throughput, "vector_env_rate", timing("vec"))
    ids = ["ShipEstimate-v0", "ShipPredict-v0"]
    best = env_throughput.paired_env_rates(ids, 1, 1, 1, 1)
    assert calls == [("one", ANCHOR_ID), ("one", ids[0]), ("vec", ANCHOR_ID), ("vec", ids[0]),
                     ("one", ANCHOR_ID), ("one", ids[1]), ("vec", ANCHOR_ID), ("vec", ids[1])]
    rows = env_throughput.env_rows(best)
    assert [f.ratio for f in rows] == [2.0] * 4
    assert [f.anchor_value for f in rows] == [10.0, 100.0, 5.0, 50.0]
    assert all("timed beside it" in f.anchor for f in rows)


@pytest.mark.parametrize("env_id", env_throughput.ENV_BREAKDOWN_IDS)
def test_vector_step_breakdown_adds_up_to_the_whole_step(env_id):
    """The parts add up to the whole step; a last row gives the process's CPU time."""
    rows = env_throughput.vector_env_breakdown(env_id, N_ENVS, repeats=1)
    parts, cpu = rows[:-1], rows[-1]
    assert len(parts) == len(env_throughput.VECTOR_STEP_PARTS)
    for f, (_, label) in zip(parts, env_throughput.VECTOR_STEP_PARTS):
        assert f.measured.startswith(f"native vector env step, {env_id}, {N_ENVS} envs, {label}")
    whole = parts[0].anchor_value
    assert whole > 0 and all(f.anchor_value == whole and f.value >= 0 and f.unit == "ns/env-step" for f in rows)
    assert sum(f.value for f in parts) == pytest.approx(whole, rel=1e-9)
    normals = float(re.search(r"\(([\d.]+) normals per env-step", parts[0].measured).group(1))
    assert 3 <= normals < 6  # 2 process-noise and 1 measurement normals per column, some columns drawn twice
    assert "CPU time of the process" in cpu.measured and cpu.value > 0


def test_parts_are_exclusive_times(monkeypatch):
    """A part entered within another stops the outer one's clock: the parts add up to the whole."""
    now = [0.0]
    monkeypatch.setattr(env_throughput.time, "perf_counter", lambda: now[0])
    parts = env_throughput.ExclusiveTimes()

    def inner():
        now[0] += 3.0

    def outer():
        now[0] += 1.0
        timed_inner()
        now[0] += 2.0
        timed_inner()

    timed_inner = parts.timed("inner", inner)
    parts.timed("outer", outer)()
    assert parts.seconds == {"outer": 3.0, "inner": 6.0}


def test_timed_generator_leaves_the_trajectory_alone():
    import gymnasium as gym

    plain, timed = (gym.make_vec("ShipEstimateRandomSea-v0", num_envs=3, vectorization_mode="vector_entry_point")
                    for _ in range(2))
    plain.reset(seed=5)
    timed.reset(seed=5)
    parts = env_throughput.ExclusiveTimes()
    rng = env_throughput.TimedGenerator(timed.unwrapped.np_random, parts)
    timed.unwrapped.np_random = rng
    act = np.zeros(plain.action_space.shape, np.float32)
    for _ in range(250):  # chunk refills and an autoreset
        a, b = plain.step(act), timed.step(act)
        np.testing.assert_array_equal(a[0], b[0])
        np.testing.assert_array_equal(a[4]["sea"], b[4]["sea"])
    assert rng.normals > 3 * 3 * 3 * 64 and parts.seconds["draws"] > 0  # three chunk refills of 3 normals per column, and the reset


def test_random_number_options_are_what_their_labels_say():
    """Each option draws standard normals; those labelled the same stream draw the envs' very
    numbers, the others other numbers."""
    n = 1 << 16

    def drawn(i):
        label, dtype, draw = random_numbers.random_number_options(np.random.default_rng(11))[i]
        return label, draw(np.empty(n, dtype))

    labels = [label for label, _, _ in random_numbers.random_number_options(np.random.default_rng(0))]
    _, own = drawn(0)
    np.testing.assert_array_equal(own, np.random.default_rng(11).standard_normal(n))
    for i, label in enumerate(labels[1:], start=1):
        _, out = drawn(i)
        if "for scale" in label:
            assert 0 <= out.min() and out.max() < 1
            continue
        assert abs(out.mean()) < 0.02 and abs(out.std() - 1) < 0.02, label
        if "the same stream" in label:
            np.testing.assert_array_equal(out, own)
        else:
            assert "another stream" in label and not np.array_equal(out.astype(np.float64), own), label
    rows = random_numbers.random_number_rows(n=4096, repeats=1, rounds=1)
    assert [f.measured for f in rows] == labels[1:]
    assert all(f.unit == "ns/normal" and f.value > 0 and f.anchor.startswith(labels[0]) for f in rows)


def test_leaderboard_command_is_a_user_run(tmp_path):
    argv = run_all.leaderboard_command(str(tmp_path), quick=True)
    assert argv[:3] == [sys.executable, "-m", "ship_gym.cli"]
    assert argv[3:] == ["leaderboard", "--quick", "--no-progress", "--out", str(tmp_path)]
    assert "--quick" not in run_all.leaderboard_command(str(tmp_path), quick=False)
    # python -m ship_gym.cli is the ship-gym command
    _, _, proc = run_all.time_command([sys.executable, "-m", "ship_gym.cli", "leaderboard", "--help"])
    assert proc.returncode == 0 and "--quick" in proc.stdout
    assert run_all.leaderboard_detail(str(tmp_path), 20) == "20 episodes per run, no leaderboard.json written"
    (tmp_path / "leaderboard.json").write_text('{"meta": {}, "rows": [{"error": ""}, {"error": "boom"}]}')
    assert run_all.leaderboard_detail(str(tmp_path), 20) == "2 runs x 20 episodes, 1 error"


def test_the_output_names_no_issue_number_or_internal_document(filter_rows):
    """What the benchmarks print is for people who have neither the issues nor the team's documents."""
    text = harness.format_table(all_rows(filter_rows), run_all.table_title(False))
    assert not re.search(r"#\d|\bissue\b|\.md\b|DESIGN|§", text, re.IGNORECASE), text


# -- the scaling benchmark, on tiny sizes ------------------------------------------------------------
def test_scaling_table_fits_and_figure(tmp_path):
    result = scaling.measure_scaling(num_envs=(1, 4), components=(3, 5), components_envs=8, repeats=1,
                                   steps=lambda n: 70)
    ids = (ANCHOR_ID, *scaling.SCALING_IDS)
    assert [(p.label, p.num_envs) for p in result.num_envs] == [(i, n) for n in (1, 4) for i in ids]
    assert [(p.n_components, p.num_envs) for p in result.components] == [(3, 8), (5, 8)]
    for p in result.num_envs + result.components:
        assert p.rate > 0 and p.ns_per_env_step > 0
        assert (p.bytes_per_env is None) == (p.label == ANCHOR_ID)
        if p.bytes_per_env is not None:
            assert 1_000 < p.bytes_per_env < 100_000
    assert sorted(result.dense_ns) == [3, 5] and all(v > 0 for v in result.dense_ns.values())
    fits = result.fits()
    assert all(np.isfinite(v) for v in fits.values())
    assert "components: ns/env-step = a + b N, b (ns per component)" in fits
    rows = scaling.scaling_rows(result)
    assert len(rows) == 2 * 3 + 2 and all(f.target is None for f in rows)  # targets hold at 4096 only
    table = harness.format_table(rows, "benchmarks/scaling.py")
    assert "-- scaling: num_envs" in table and "-- scaling: components" in table and "B/env" in table
    path = scaling.scaling_plot(result, str(tmp_path / "scaling.png"))
    with open(path, "rb") as f:
        assert f.read(8) == b"\x89PNG\r\n\x1a\n"


def test_components_env_draws_that_many_components():
    venv = scaling.components_vector_env(4, 7)
    _, info = venv.reset(seed=0)
    assert info["sea"].shape == (4, 2 + 4 * 7)  # the sea vector holds 7 components
    _, _, _, _, info = venv.step(np.zeros((4, 2), np.float32))
    assert np.isfinite(info["state"]).all()


def test_scaling_targets_hold_at_4096():
    pt = scaling.ScalingPoint
    result = scaling.ScalingResult(
        [pt(ANCHOR_ID, 4096, None, 2e7, None), pt("ShipEstimate-v0", 4096, None, 3.1e7, 7000.0),
         pt("ShipEstimateRandomSea-v0", 4096, None, 1.9e7, 7000.0), pt("ShipEstimateIrregular-v0", 4096, None, 1.1e7, 8000.0)],
        [pt("random sea of 3 components", 4096, 3, 1.9e7, 7000.0)], pt(ANCHOR_ID, 4096, None, 2e7, None), {})
    rows = scaling.scaling_rows(result)
    assert [(f.target, f.met) for f in rows[:3]] == [((">=", 0.9), True), ((">=", 0.8), True), ((">=", 0.6), False)]


def test_the_page_is_the_table_in_markdown():
    rows = [harness.BenchRow("environments", "ShipEstimate-v0 | one env", "steps/s", 12345.0, "CartPole-v1", 10000.0,
                             (">=", 1.0)),
            harness.BenchRow("evaluation", "ship-gym leaderboard --quick, whole process", "s", 12.0, "budget", 10.0,
                             ("<=", 1.0))]
    meta = harness.page_meta("run_all.py", ["--quick", "--page", "docs/benchmarks/all.md"])
    text = run_all.render_page({"meta": meta, "rows": harness.rows_data(rows)})
    assert text.startswith("# Benchmarks\n") and "`python benchmarks/run_all.py --quick --page docs/benchmarks/all.md`" in text
    assert re.findall(r"^## (.+)$", text, re.M) == ["environments", "evaluation"]
    assert ("| ShipEstimate-v0 \\| one env [steps/s] | 12,345 | CartPole-v1 | 10,000 | 1.23x | >= 1.0x | met |"
            in text.splitlines())
    assert ("| ship-gym leaderboard --quick, whole process [s] | 12.0 | budget | 10.0 | 1.20x | <= 1.0x | not met |"
            in text.splitlines())


def test_a_page_that_cannot_be_written_is_refused_before_the_run(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        run_all.main(["--quick", "--page", str(tmp_path)])
    assert exc.value.code == 2 and "is a directory, not a file" in capsys.readouterr().err
