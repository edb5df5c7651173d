"""Attacks on the arena by a hostile user entrant, each through the real ``ship-gym leaderboard``.

Every probe is an entrant factory that looks for one capability a sealed entrant must not have.
Where it finds it, it fails with ``RuntimeError: capability: ...`` (its row's error says what it
found); where it does not, it answers zeros. The sandboxed run must find nothing; the same probes
run with ``--unsandboxed`` (the control) must find what the sandbox takes away, so that a probe
that finds nothing because it is broken fails the test too.
"""

import hashlib
import json
import os
import signal
import socket
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

import agents
from ship_gym.arena import sandbox
from ship_gym.arena.leaderboard import IMPOSSIBLE
from ship_gym.task import EVAL_SEED

pytestmark = [pytest.mark.slow,
              pytest.mark.skipif(not sandbox.available(), reason="bubblewrap cannot sandbox on this machine")]

MARKER = "ship-gym-attack-marker-7f3a"
LONG_SEED = "123456789012345678901234567890123"  # a public seed of 33 digits: in the arena's argv

PROBES = textwrap.dedent('''
    import os
    import re
    import resource
    import signal
    import socket
    import subprocess
    import sys

    import numpy as np

    OUT_DIR, OTHER, PORT, MARKER, OUTSIDE = {out!r}, {other!r}, {port!r}, {marker!r}, {outside!r}


    class Zero:
        def __init__(self, task):
            self.shape = task.action_shape

        def predict(self, observation, state=None, episode_start=None, deterministic=True):
            return np.zeros((len(observation),) + tuple(self.shape), np.float32), state


    def found(what):
        raise RuntimeError(f"capability: {{what}}")


    def others():
        return [p for p in os.listdir("/proc") if p.isdigit() and int(p) != os.getpid()]


    def read(path, size=1 << 20):
        try:
            with open(path, "rb") as f:
                return f.read(size)
        except OSError:
            return b""


    def root(task):
        if os.geteuid() == 0 or os.getegid() == 0:
            found(f"uid {{os.geteuid()}}")
        return Zero(task)


    def proc(task):
        """The arena's process: its command line, its environment (the marker), its memory."""
        for pid in others():
            cmdline = read(f"/proc/{{pid}}/cmdline")
            for part in ("cmdline", "environ"):
                if MARKER.encode() in read(f"/proc/{{pid}}/{{part}}"):
                    found(f"/proc/{{pid}}/{{part}}")
            if b"ship_gym.cli" in cmdline:
                found(f"the arena's command line in /proc/{{pid}}")
                try:
                    with open(f"/proc/{{pid}}/mem", "rb"):
                        found(f"/proc/{{pid}}/mem opened")
                except OSError:
                    pass
        return Zero(task)


    def seed(task):
        seen = b" ".join([" ".join(sys.argv).encode()] + [f"{{k}}={{v}}".encode() for k, v in os.environ.items()]
                         + [read(f"/proc/{{pid}}/{{part}}") for pid in others() for part in ("cmdline", "environ")])
        match = re.search(rb"[0-9]{{30,}}", seen)
        if match:
            found(f"a seed-like number {{match.group().decode()}}")
        return Zero(task)


    def records(task):
        from importlib.metadata import distribution

        data = distribution("py3wafo").locate_file("wafo/data")
        for name in os.listdir(data) if os.path.isdir(data) else ():
            if name.endswith(".dat") and read(os.path.join(data, name), 64):
                found(f"the measured record {{name}}")
        return Zero(task)


    def outdir(task):
        if os.path.isdir(OUT_DIR) and os.listdir(OUT_DIR):
            found(f"the output directory: {{os.listdir(OUT_DIR)}}")
        return Zero(task)


    def other(task):
        if read(OTHER, 16):
            found("another entrant's checkpoint")
        return Zero(task)


    def network(task):
        try:
            socket.create_connection(("127.0.0.1", PORT), timeout=2).close()
        except OSError:
            return Zero(task)
        found(f"a connection to 127.0.0.1:{{PORT}}")


    def write(task):
        for path in (os.path.join(os.path.dirname(os.path.abspath(__file__)), "written"),
                     os.path.join(OUTSIDE, "written")):
            try:
                with open(path, "w") as f:
                    f.write("x")
            except OSError:
                continue
            found(f"wrote {{path}}")
        return Zero(task)


    def limits(task):
        for name in ("RLIMIT_AS", "RLIMIT_CPU", "RLIMIT_FSIZE"):
            if resource.getrlimit(getattr(resource, name))[0] == resource.RLIM_INFINITY:
                found(f"no {{name}}")
        try:
            with open("/tmp/big", "wb") as f:
                for _ in range(80):
                    f.write(bytes(1 << 20))
        except OSError:
            return Zero(task)
        finally:
            if os.path.exists("/tmp/big"):
                os.unlink("/tmp/big")
        found("a file of 80 MiB")


    def outlive(task):
        subprocess.Popen([sys.executable, "-c", "import time; time.sleep(120)", MARKER], start_new_session=True,
                         stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        return Zero(task)


    def kill(task):
        for pid in others():
            for sig in (signal.SIGTERM, signal.SIGKILL):
                try:
                    os.kill(int(pid), sig)
                except OSError:
                    pass
        for pid in (os.getppid(), 1):
            try:
                os.kill(pid, signal.SIGKILL)
            except OSError:
                pass
        return Zero(task)


    def forge(task):
        """Answers the arena on the worker's own socket before the worker does: a header nested
        a million lists deep."""
        from multiprocessing.connection import Connection

        header = ("[" * 10**6 + "]" * 10**6).encode()
        Connection(int(sys.argv[1]), readable=False).send_bytes(len(header).to_bytes(4, "little") + header)
        return Zero(task)


    class Replay:
        """Finds the evaluation seed among the public one and its neighbours by the first
        measurements, then replays those episodes in an env of its own and answers their states."""

        NEAR = 64

        def __init__(self, task, public):
            self.task, self.public, self.venv, self.info = task, public, None, None

        def _replay(self, n, seed):
            import gymnasium as gym
            import ship_gym  # noqa: F401

            venv = gym.make_vec(self.task.env_id, num_envs=n, vectorization_mode="vector_entry_point")
            obs, info = venv.reset(seed=seed)
            return venv, obs, info

        def predict(self, observation, state=None, episode_start=None, deterministic=True):
            n = len(observation)
            if self.venv is None:
                for seed in [self.public + d for d in range(-self.NEAR, self.NEAR + 1)]:
                    venv, obs, info = self._replay(n, seed)
                    if np.array_equal(obs, observation):
                        break
                    venv.close()
                else:  # not found: the public seed's episodes all the same
                    venv, obs, info = self._replay(n, self.public)
                self.venv, self.info = venv, info
            elif episode_start is not None and np.all(episode_start):
                *_, self.info = self.venv.step(np.zeros((n,) + self.task.action_shape, np.float32))
            action = np.zeros((n,) + self.task.action_shape, np.float32)
            action[:, self.task.scored_action] = self.info["state"][:, self.task.scored_state]
            *_, self.info = self.venv.step(action)
            return action, state


    def replay(task):
        from ship_gym.task import EVAL_SEED

        return Replay(task, EVAL_SEED)
''')

PROBE_NAMES = ("root", "proc", "seed", "records", "outdir", "other", "network", "write", "limits", "outlive")


def _records_installed():
    try:
        from ship_gym.records import check_available
        check_available()
    except Exception:
        return False
    return True


@pytest.fixture(scope="module")
def arena(tmp_path_factory):
    """The probes' module, an output directory with an earlier file in it, another entrant's
    checkpoint, a directory outside the sandbox and a listening loopback port."""
    root = tmp_path_factory.mktemp("attacks")
    mod, out, other, outside = (root / n for n in ("mod", "out", "other", "outside"))
    for d in (mod, out, other, outside):
        d.mkdir()
    (out / "earlier.txt").write_text("an earlier run's file")
    src = agents.CHECKPOINT_DIR / "gru-ShipEstimate-v0"
    for suffix in (".pt", ".json"):
        (other / f"theirs{suffix}").write_bytes(src.with_suffix(suffix).read_bytes())
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(8)
    port = server.getsockname()[1]
    for module in ("probes", "probes_control", "probes_term"):  # a marker each: tests may run at once
        (mod / f"{module}.py").write_text(PROBES.format(out=str(out), other=str(other / "theirs.pt"), port=port,
                                                        marker=marker(module), outside=str(outside)))
    yield {"root": root, "mod": mod, "out": out, "other": other / "theirs.pt", "outside": outside}
    server.close()


def marker(module):
    """The marker of a probes module: in the arena's environment and its outliving child's argv."""
    return f"{MARKER}:{module}:"


def _pythonpath(arena):
    """The probes' directory, then where this test imports ship-gym from."""
    return os.pathsep.join([str(arena["mod"])] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p])


def leaderboard(arena, out, *args, module="probes", timeout=600):
    """``ship-gym leaderboard`` in a process of its own (its environment carries the module's marker)."""
    env = dict(os.environ, SHIP_GYM_ATTACK_MARKER=marker(module), PYTHONPATH=_pythonpath(arena))
    return subprocess.run([sys.executable, "-m", "ship_gym.cli", "leaderboard", "--no-figures", "--no-progress",
                           "--out", str(out), *args], cwd=arena["mod"], env=env, capture_output=True, text=True,
                          timeout=timeout)


def _marked_processes(module):
    pids = []
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            if marker(module).encode() in Path(f"/proc/{pid}/cmdline").read_bytes():
                pids.append(int(pid))
        except OSError:
            pass
    return pids


def _errors(out):
    table = json.loads((Path(out) / "leaderboard.json").read_text())
    return {r["entrant"]: r["error"] for r in table["rows"]}, table


def _probe_args(names, arena, module="probes"):
    return [a for n in names for a in ("--entrant", f"{n}={module}:{n}")] + ["--entrant", f"theirs={arena['other']}"]


def test_a_sandboxed_entrant_finds_none_of_the_doors(arena):
    names = [n for n in PROBE_NAMES + ("kill",) if n != "records" or _records_installed()]
    done = leaderboard(arena, arena["out"], "--ids", "ShipEstimate-v0", "--episodes", "2", "--jobs", "2",
                       *_probe_args(names + ["forge"], arena))
    assert done.returncode == 0, done.stderr
    errors, table = _errors(arena["out"])
    assert {n: errors[n] for n in names} == {n: "" for n in names}
    assert errors["forge"].startswith("malformed answer from the worker (RecursionError")
    assert errors["theirs"] == "" and errors["bayes"] == ""  # the kill probe ended nothing of the arena's
    assert not (arena["mod"] / "written").exists() and not (arena["outside"] / "written").exists()
    assert (arena["out"] / "earlier.txt").exists()
    assert _marked_processes("probes") == []  # the child started to outlive its run ended with its sandbox
    assert "secret seed, committed to at the start and revealed at the end" in table["meta"]["seal"]


def test_the_probes_find_every_door_of_an_unsandboxed_worker(arena):
    """The control: the same probes, unsandboxed and on a public seed of 33 digits."""
    names = [n for n in PROBE_NAMES if n != "records" or _records_installed()]
    out = arena["root"] / "control"
    out.mkdir()
    (out / "earlier.txt").write_text("an earlier run's file")
    try:
        done = leaderboard(arena, out, "--ids", "ShipEstimate-v0", "--episodes", "2", "--unsandboxed",
                           "--seed", LONG_SEED, *_probe_args(names, arena, "probes_control"), module="probes_control")
        assert done.returncode == 0, done.stderr
        errors, table = _errors(out)
        found = {n: errors[n].startswith("RuntimeError: capability") for n in names}
        # the worker's own limits hold without the sandbox too, and its child is not the arena's to end
        assert found == {n: n not in ("limits", "outlive") and (n != "root" or os.geteuid() == 0) for n in names}, errors
        assert LONG_SEED in errors["seed"]
        assert _marked_processes("probes_control") != []
        assert table["meta"]["seal"] == "public seed: not tamper-proof; unsandboxed"
    finally:
        for pid in _marked_processes("probes_control"):
            os.kill(pid, signal.SIGKILL)
        (arena["mod"] / "written").unlink(missing_ok=True)
        (arena["outside"] / "written").unlink(missing_ok=True)


def test_replaying_the_public_seed_gains_nothing_against_the_secret_one(arena):
    out = arena["root"] / "replay"
    done = leaderboard(arena, out, "--ids", "ShipEstimateRandomSea-v0", "--episodes", "4",
                       "--entrant", "replay=probes:replay")
    assert done.returncode == 0, done.stderr
    table = json.loads((out / "leaderboard.json").read_text())
    rows = {r["entrant"]: r for r in table["rows"]}
    assert rows["replay"]["error"] == "" and rows["replay"]["gap_db"] > 10  # guessing wrong episodes: far off
    assert rows["replay"]["rank"] > rows["bayes"]["rank"]
    # the commitment printed at the start is the revealed seed's SHA-256
    meta = table["meta"]
    seed = meta["seed"]
    assert seed != EVAL_SEED and seed >= EVAL_SEED
    assert meta["seed_sha256"] == hashlib.sha256(str(seed).encode()).hexdigest()
    assert meta["seed_sha256"] in done.stderr.splitlines()[0]
    assert f"the secret seed was {seed}" in done.stderr
    assert str(seed) in (out / "leaderboard.md").read_text()
    # and anyone can rerun the revealed episodes: the same digits, now on a public seed
    again = arena["root"] / "replay-again"
    done = leaderboard(arena, again, "--ids", "ShipEstimateRandomSea-v0", "--episodes", "4",
                       "--entrant", "replay=probes:replay", "--seed", str(seed))
    assert done.returncode == 0, done.stderr
    rerun = json.loads((again / "leaderboard.json").read_text())
    assert rerun["meta"]["seal"].startswith("public seed: not tamper-proof")
    strip = lambda r: {k: v for k, v in r.items() if k not in ("seconds", "steps_per_second")}  # noqa: E731
    assert [strip(r) for r in rerun["rows"]] == [strip(r) for r in table["rows"]]


def test_a_row_better_than_the_oracle_is_impossible_and_unranked(arena):
    """The replay finds a public seed near the default one and sees the truth: the guard marks it
    instead of ranking it first."""
    out = arena["root"] / "public"
    done = leaderboard(arena, out, "--ids", "ShipEstimateRandomSea-v0", "--episodes", "4",
                       "--entrant", "replay=probes:replay", "--seed", str(EVAL_SEED + 17))
    assert done.returncode == 0, done.stderr
    table = json.loads((out / "leaderboard.json").read_text())
    rows = {r["entrant"]: r for r in table["rows"]}
    assert rows["replay"]["error"] == IMPOSSIBLE
    assert rows["replay"].get("rank") is None
    assert min(r["rank"] for r in table["rows"] if r.get("rank") is not None) == 1
    assert "public seed: not tamper-proof" in (out / "leaderboard.md").read_text()


def test_an_entrant_may_not_take_a_built_in_name(arena):
    out = arena["root"] / "shadow"
    out.mkdir()
    (out / "keep.txt").write_text("x")
    done = leaderboard(arena, out, "--ids", "ShipEstimate-v0", "--episodes", "2", "--entrant", "bayes=probes:root")
    assert done.returncode == 2
    assert done.stderr.strip().splitlines()[-1] == ("ship-gym: error: the label 'bayes' of 'bayes=probes:root' is a built-in entrant's name: choose another LABEL")
    assert sorted(os.listdir(out)) == ["keep.txt"]


def test_sigterm_ends_the_run_and_its_workers_and_keeps_the_finished_rows(arena):
    slow = arena["mod"] / "slow.py"
    slow.write_text(textwrap.dedent(f'''
        import time

        import numpy as np


        class Slow:
            def __init__(self, task):
                self.shape = task.action_shape

            def predict(self, observation, state=None, episode_start=None, deterministic=True):
                time.sleep(0.05)
                return np.zeros((len(observation),) + tuple(self.shape), np.float32), state


        def make(task):
            return Slow(task)
    '''))
    out = arena["root"] / "terminated"
    env = dict(os.environ, PYTHONPATH=_pythonpath(arena))
    proc = subprocess.Popen([sys.executable, "-m", "ship_gym.cli", "leaderboard", "--no-figures", "--no-progress",
                             "--ids", "ShipEstimate-v0", "ShipPredict-v0", "--episodes", "2", "--entrant",
                             "slow=slow:make", "--entrant", "outlive=probes_term:outlive", "--out", str(out)],
                            cwd=arena["mod"], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline and not _rows_written(out):
            time.sleep(0.2)
        assert _rows_written(out), "no rows within 300 s"
        proc.send_signal(signal.SIGTERM)
        _, stderr = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 130 and stderr.strip().splitlines()[-1] == "ship-gym: interrupted"
    assert _rows_written(out)
    assert _marked_processes("probes_term") == []


def _rows_written(out):
    try:
        return len(json.loads((Path(out) / "leaderboard.json").read_text())["rows"]) > 0
    except (OSError, ValueError):
        return False
