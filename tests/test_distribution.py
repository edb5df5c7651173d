"""The version in one place, and the distribution: what ``pip install ship-gym`` gives a user.

The slow test builds the sdist and the wheel (``python -m build``), installs the wheel without
extras into a fresh venv and runs ``ship-gym leaderboard --quick`` from an empty directory. It is
slow (minutes: two isolated builds, torch's install, a quick leaderboard) because that is the only
way to see what a user's ``pip install`` gets: the suite itself always runs with the extras.
"""

import os
import re
import shutil
import subprocess
import sys
import tarfile
import tomllib
from pathlib import Path

import pytest

import ship_gym
from ship_gym.cli import build_parser

ROOT = Path(__file__).resolve().parents[1]


def test_version_lives_in_one_place(capsys):
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert "version" not in project["project"] and "version" in project["project"]["dynamic"]
    assert project["tool"]["setuptools"]["dynamic"]["version"] == {"attr": "ship_gym.__version__"}
    assert re.fullmatch(r"\d+\.\d+\.\d+([.-]?\w+)?", ship_gym.__version__)
    with pytest.raises(SystemExit) as exit_:
        build_parser().parse_args(["--version"])
    assert exit_.value.code == 0
    assert capsys.readouterr().out.strip() == f"ship-gym {ship_gym.__version__}"


def _tracked(*paths: str) -> list[str]:
    """The files git tracks (under ``paths``), as a clone holds them."""
    try:
        listed = subprocess.run(["git", "ls-files", "-z", *paths], cwd=ROOT, capture_output=True, text=True)
    except FileNotFoundError:
        pytest.skip("git is not installed")
    if listed.returncode or not listed.stdout:
        pytest.skip("not a git checkout")
    return [p for p in listed.stdout.split("\0") if p and (ROOT / p).is_file()]


def _run(cmd, **kwargs):
    done = subprocess.run(cmd, capture_output=True, text=True, **kwargs)
    assert done.returncode == 0, f"{' '.join(map(str, cmd))} exited {done.returncode}\n{done.stdout[-3000:]}\n{done.stderr[-3000:]}"
    return done


@pytest.mark.slow
def test_wheel_without_extras_runs_the_quick_leaderboard(tmp_path):
    pytest.importorskip("build")
    import zipfile

    # built from a copy of the tracked files: what a clone holds, and no egg-info left in the tree
    src = tmp_path / "src"
    for path in _tracked():
        (src / path).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / path, src / path)
    dist = tmp_path / "dist"
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    _run([sys.executable, "-m", "build", "--outdir", str(dist), str(src)], env=env)
    wheel = next(dist.glob("ship_gym-*.whl"))
    sdist = next(dist.glob("ship_gym-*.tar.gz"))
    names = set(zipfile.ZipFile(wheel).namelist())
    package_files = set(_tracked("ship_gym", "agents", "baselines"))  # the code and the checkpoints
    assert package_files <= names, sorted(package_files - names)
    with tarfile.open(sdist) as archive:  # members are ship_gym-VERSION/PATH
        in_sdist = {name.split("/", 1)[1] for name in archive.getnames() if "/" in name}
    assert package_files | {"README.md", "CHANGELOG.md", "pyproject.toml"} <= in_sdist, \
        sorted(package_files - in_sdist)
    assert sum(n.startswith("agents/checkpoints/") and n.endswith(".pt") for n in names) >= 20

    # A fresh venv, the wheel without extras: pip resolves the declared dependencies (not
    # --no-deps: the test proves they suffice), from pip's configured sources and any
    # directories of wheels in SHIP_GYM_WHEELHOUSE, with torch held to the build installed here.
    venv = tmp_path / "venv"
    _run([sys.executable, "-m", "venv", str(venv)], env=env)
    python = venv / "bin" / "python"
    # --no-compile: byte-compiling all of torch's sources took half of the install; the few modules
    # the command imports compile when first imported
    pip = [str(python), "-m", "pip", "install", "-q", "--no-compile", "--disable-pip-version-check"]
    links = [p for p in os.environ.get("SHIP_GYM_WHEELHOUSE", "").split(os.pathsep) if p]
    # the torch of this interpreter, exactly (2.13.0+cpu here): an unpinned build is a multi-GB download
    from importlib.metadata import version as installed_version

    constraints = tmp_path / "constraints.txt"
    constraints.write_text(f"torch=={installed_version('torch')}\n")
    _run(pip + [f"--find-links={p}" for p in links] + ["-c", str(constraints), str(wheel)], env=env)
    freeze = _run([str(python), "-m", "pip", "freeze"], env=env).stdout
    assert f"torch=={installed_version('torch')}" in freeze.split(), freeze
    assert re.search(r"^ship-gym @ file:|^ship[-_]gym==", freeze, re.M | re.I), freeze
    for extra in ("py3wafo", "ray", "capytaine"):
        assert not re.search(rf"^{extra}==", freeze, re.M | re.I), f"{extra} came with the base install"

    work = tmp_path / "empty"
    work.mkdir()
    version = _run([str(venv / "bin" / "ship-gym"), "--version"], cwd=work, env=env)
    assert version.stdout.strip() == f"ship-gym {ship_gym.__version__}"
    done = _run([str(venv / "bin" / "ship-gym"), "leaderboard", "--quick", "--no-progress"], cwd=work, env=env)
    for table in ("leaderboard.md", "leaderboard.csv", "leaderboard.json", "index.html"):
        assert (work / "results" / table).is_file(), table
    notices = [line for line in done.stderr.splitlines() if "left out" in line]
    assert len(notices) == 1 and "pip install 'ship-gym[records]'" in notices[0], done.stderr
    assert "ShipEstimate-v0" in done.stdout and "Traceback" not in done.stderr
