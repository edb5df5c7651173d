"""ship_gym.io.atomic_write: a target is old or new, never partial; a killed writer's temporary
is removed by the next write of the same target, and nothing else is."""

import os
import random
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from ship_gym.io import atomic_write

ROOT = Path(__file__).resolve().parents[1]

pytestmark = pytest.mark.skipif(os.name != "posix", reason="PIDs and SIGKILL: POSIX only")


def _dead_pid() -> int:
    """The PID of a process that has ended and been reaped."""
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    try:
        os.kill(proc.pid, 0)
    except ProcessLookupError:
        return proc.pid
    pytest.skip("the PID of the finished process was taken again at once")


def _temporaries(directory: Path) -> list[str]:
    return sorted(p.name for p in directory.iterdir() if p.name.endswith(".tmp"))


def test_a_dead_writers_temporary_is_removed_and_nothing_else(tmp_path):
    target = tmp_path / "table.md"
    target.write_text("old")
    dead, live = _dead_pid(), os.getpid()
    stale = f".table.md.{dead}-abc_1234.tmp"
    kept = [
        f".table.md.{live}-abc_1234.tmp",  # a live writer's (this process, another thread)
        ".table.md.abc_1234.tmp",  # the older name without a PID: nothing tells whether it is in use
        f".table.md.1.{dead}-abc_1234.tmp",  # the temporary of target "table.md.1"
        f".table.{dead}-abc_1234.tmp",  # of target "table"
        f".other.md.{dead}-abc_1234.tmp",  # of target "other.md"
        f".table.md.{dead}.abc_1234.tmp",  # not the pattern (a dot, not a dash)
        f".table.md.{dead}-abc_1234.tmp.bak",  # not the pattern
        f"table.md.{dead}-abc_1234.tmp",  # not hidden: not the pattern
        "notes.txt",
    ]
    for name in [stale, *kept]:
        (tmp_path / name).write_text("x")
    atomic_write(target, "new")
    assert target.read_text() == "new"
    assert not (tmp_path / stale).exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(kept + ["table.md"])
    assert all((tmp_path / name).read_text() == "x" for name in kept)


_WRITER = textwrap.dedent("""
    import os, sys, time
    sys.path.insert(0, {root!r})
    from ship_gym.io import atomic_write

    target, ready, mode = sys.argv[1], sys.argv[2], sys.argv[3]
    payloads = [b"a" * (1 << 20), b"b" * (1 << 20)]

    def half_then_hang(fh):
        fh.write(payloads[0][: 1 << 19])
        fh.flush()
        open(ready, "w").close()
        time.sleep(60)

    def in_pieces(payload):
        def write(fh):
            for i in range(0, len(payload), 1 << 14):
                fh.write(payload[i : i + (1 << 14)])
        return write

    if mode == "hang":
        atomic_write(target, half_then_hang)
    else:
        open(ready, "w").close()
        k = 0
        while True:
            atomic_write(target, in_pieces(payloads[k % 2]))
            k += 1
""")


def _start_writer(tmp_path, target, mode):
    ready = tmp_path / "ready"
    if ready.exists():
        ready.unlink()
    script = tmp_path / "writer.py"
    script.write_text(_WRITER.format(root=str(ROOT)))
    proc = subprocess.Popen([sys.executable, str(script), str(target), str(ready), mode])
    deadline = time.monotonic() + 30
    while not ready.exists():
        assert proc.poll() is None, "the writer died before it started writing"
        assert time.monotonic() < deadline, "the writer never started"
        time.sleep(0.005)
    return proc


def _kill(proc):
    proc.send_signal(signal.SIGKILL)
    proc.wait()  # reaped: its PID is dead, not a zombie


def test_a_writer_killed_mid_write_leaves_the_old_file_and_the_next_write_cleans_up(tmp_path):
    target = tmp_path / "results.json"
    atomic_write(target, b"old")
    proc = _start_writer(tmp_path, target, "hang")
    _kill(proc)
    assert target.read_bytes() == b"old"  # never the half-written new contents
    left = _temporaries(tmp_path)
    assert len(left) == 1 and left[0].startswith(f".results.json.{proc.pid}-")  # the killed writer's
    assert (tmp_path / left[0]).stat().st_size == 1 << 19
    atomic_write(target, b"new")
    assert target.read_bytes() == b"new"
    assert _temporaries(tmp_path) == []


def test_writers_killed_at_random_moments_leave_old_or_new_never_partial(tmp_path):
    target = tmp_path / "table.bin"
    atomic_write(target, b"old")
    whole = {b"old", b"a" * (1 << 20), b"b" * (1 << 20)}
    rng = random.Random(0)
    for _ in range(6):
        proc = _start_writer(tmp_path, target, "loop")
        time.sleep(rng.uniform(0.0, 0.08))
        _kill(proc)
        assert target.read_bytes() in whole
        assert len(_temporaries(tmp_path)) <= 1  # at most the one it was writing
    atomic_write(target, b"last")
    assert target.read_bytes() == b"last" and _temporaries(tmp_path) == []


def test_a_failed_write_keeps_the_old_file_and_leaves_no_temporary(tmp_path):
    target = tmp_path / "t.txt"
    atomic_write(target, "old")

    def fail(fh):
        fh.write(b"partial")
        raise RuntimeError("boom")

    with pytest.raises(RuntimeError):
        atomic_write(target, fail)
    assert target.read_text() == "old" and _temporaries(tmp_path) == []
