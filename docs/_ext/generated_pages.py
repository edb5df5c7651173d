"""A Sphinx extension that writes the pages made from the code, at build time: one per
registered ship-gym id, and the API reference of every public module.

Each page is made from what the code declares, so that it cannot drift from it: the id's
registry entry (entry points, ``max_episode_steps``), its :class:`~ship_gym.task.TaskSpec` (spaces,
dt, horizon, what is scored, the sea and its public prior) and the docstring of its env class,
read in Gymnasium's fixed sections. A docstring may write its sections as Markdown headings
(``## Rewards``) or as unindented names over an indented body (``Rewards`` then the text); it
may give the two spaces in one ``Spaces`` section (a paragraph starting ``Observation`` and one
starting ``Action``). A section missing, or one of a name not known here, stops the build with
the id and the name: a new id gets its page only once its docstring says everything a page holds.

The API reference (``api/PACKAGE.md``) is an ``automodule`` of every module of the packages
:data:`API_PACKAGES` whose name has no leading underscore, found by walking them: a new module
is in it without anyone adding it.

The pages go to ``envs/`` and ``api/`` in the source directory, rewritten only when their text
changes, so that an unchanged build reads nothing again.
"""

from __future__ import annotations

import importlib
import os
import pkgutil
import re
import textwrap
from pathlib import Path

from sphinx.errors import ExtensionError

SECTIONS = ("Description", "Action Space", "Observation Space", "Rewards", "Starting State", "Episode End",
            "Arguments", "Version History")
"""Gymnasium's fixed sections of an env page, in its order."""

SUBSECTIONS = {"info": "Observation Space"}
"""Sections a docstring may add, and the fixed section whose page section holds them."""

_NAMES = {name.lower(): name for name in SECTIONS}
_KNOWN = set(_NAMES) | {"spaces"} | set(SUBSECTIONS)
OUT_DIR = "envs"
API_DIR = "api"
API_PACKAGES = {
    "ship_gym": "The library: model, seas, task, envs, records, buoys, and the ship-gym command.",
    "ship_gym.arena": "Entrants, sealed workers, rollout and scoring, intervals, the leaderboard, its figures and page, "
                      "benchmarks, Ray.",
    "baselines": "The Kalman filters of the seed as fixed policies, the adaptive bank, the Bayes estimator, the buoy "
                 "baselines.",
    "agents": "The learned estimators: networks, training, the SB3 route, shipped checkpoints.",
}
"""The packages of the API reference, one page each (``ship_gym`` without its ``arena``)."""


def docstring_sections(doc: str, where: str) -> dict[str, str]:
    """``{lowercase section name: its text}`` of an env docstring, its first paragraph under
    ``"summary"``. ``where`` names the docstring in errors."""
    lines = textwrap.dedent("\n".join(doc.splitlines()[1:])).splitlines()
    found: dict[str, list[str]] = {"summary": [doc.splitlines()[0].strip()]}
    current = "summary"
    for i, line in enumerate(lines):
        markdown = re.fullmatch(r"##\s+(.+?)\s*", line)
        following = lines[i + 1] if i + 1 < len(lines) else ""
        indented = (line.strip() and not line[0].isspace() and following.startswith("    ")
                    and not line.rstrip().endswith((".", ",", ":")))
        if markdown or indented:
            name = (markdown.group(1) if markdown else line).strip().lower()
            if name not in _KNOWN:
                raise ExtensionError(f"{where}: section {name!r} is not one of an env page's "
                                     f"({', '.join(SECTIONS)}; or 'Spaces', 'Info')")
            if name in found:
                raise ExtensionError(f"{where}: section {name!r} appears twice")
            current = name
            found[current] = []
            continue
        found[current].append(line)
    return {name: textwrap.dedent("\n".join(body)).strip() for name, body in found.items()}


def split_spaces(text: str, where: str) -> tuple[str, str]:
    """A ``Spaces`` section's ``(observation, action)`` texts: from the line starting
    ``Observation`` to the one starting ``Action``, and from there to the end."""
    lines = text.splitlines()
    starts = {word: next((i for i, l in enumerate(lines) if l.startswith(word)), None)
              for word in ("Observation", "Action")}
    if None in starts.values() or starts["Observation"] > starts["Action"]:
        raise ExtensionError(f"{where}: its 'Spaces' section must have a line starting 'Observation' and, after it, "
                             f"one starting 'Action'")
    obs, act = starts["Observation"], starts["Action"]
    return "\n".join(lines[obs:act]).strip(), "\n".join(lines[act:]).strip()


def markdown(text: str, env_ids: list[str], own: str) -> str:
    """Docstring text as MyST Markdown: reST roles ``:mod:`x``` become ``{mod}`x```, and every
    other registered id in double backquotes a link to its page."""
    text = re.sub(r":(py:)?(mod|class|func|data|attr|meth|obj):`", r"{\2}`", text)
    ids = "|".join(re.escape(i) for i in env_ids if i != own)
    return re.sub(rf"``({ids})``", r"[`\1`](\1.md)", text) if ids else text


def _value(value) -> str:
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, (tuple, list)):
        return "(" + ", ".join(_value(v) for v in value) + ")"
    return str(value)


def env_sections(env_id: str, env_ids: list[str]) -> dict[str, str]:
    """The page's sections of ``env_id`` (:data:`SECTIONS` plus the summary), from its entry point's docstring."""
    import gymnasium as gym

    module_name, class_name = gym.registry[env_id].entry_point.split(":")
    env_class = getattr(importlib.import_module(module_name), class_name)
    where = f"{env_id}: the docstring of {module_name}.{class_name}"
    if not env_class.__doc__:
        raise ExtensionError(f"{where} is empty")
    found = docstring_sections(env_class.__doc__, where)
    if "spaces" in found:
        if "observation space" in found or "action space" in found:
            raise ExtensionError(f"{where}: 'Spaces' and a space's own section both given")
        found["observation space"], found["action space"] = split_spaces(found.pop("spaces"), where)
    missing = [name for name in SECTIONS if name.lower() not in found]
    if missing:
        raise ExtensionError(f"{where} lacks the section(s) {', '.join(missing)}")
    for extra, parent in SUBSECTIONS.items():
        if extra in found:
            found[parent.lower()] += f"\n\n### {extra.title()}\n\n{found.pop(extra)}"
    return {name: markdown(text, env_ids, env_id) for name, text in found.items()}


def space_text(space) -> str:
    """A Box as one line: Gymnasium's own text when its bounds are uniform, else the bounds row by row."""
    import numpy as np

    low, high = np.asarray(space.low), np.asarray(space.high)
    if low.ndim < 2 or (np.all(low == low.flat[0]) and np.all(high == high.flat[0])):
        return f"`{space}`"
    rows = ", ".join(f"row {i} in [{_value(float(lo.min()))}, {_value(float(hi.max()))}]"
                     for i, (lo, hi) in enumerate(zip(low, high)))
    return f"`Box({space.shape}, {space.dtype})`: {rows}"


def env_page(env_id: str, env_ids: list[str]) -> str:
    """The Markdown page of one id."""
    import gymnasium as gym

    from ship_gym.task import task_of

    spec = gym.registry[env_id]
    try:
        task = task_of(env_id)
    except Exception as error:  # an id whose env needs an extra: the site documents every id
        raise ExtensionError(f"{env_id}: its TaskSpec cannot be read ({error}); the site documents every id, "
                             f"so it is built with every extra an id needs: pip install -e '.[docs,records]'") from error
    sections = env_sections(env_id, env_ids)
    scored = f"`info[\"state\"][{task.scored_state}]` by action `[{task.scored_action}]`"
    if task.forecasts:
        scored = (f"`info[\"state\"][{task.scored_state}]` `l` steps later by the Gaussian of action `[:, l]` "
                  f"(mean, log std), every lead `l`")
    if task.velocity_state is not None:
        scored += f"; velocity `info[\"state\"][{task.velocity_state}]` by action `[{task.velocity_action}]`"
    if task.weights is not None:
        scored += f"; per-DOF weights `{_value(task.weights)}`"
    rows = [
        ("Make", f"`gym.make(\"{env_id}\")`, `gym.make_vec(\"{env_id}\", num_envs=n)`"),
        ("Entry point", f"`{spec.entry_point}`"),
        ("Vector entry point", f"`{spec.vector_entry_point}`"),
        ("Observation space", f"`{task.observation_space}`"),
        ("Action space", space_text(task.action_space)),
        ("Family", task.family),
        ("dt", f"{_value(task.dt)} s"),
        ("Horizon", f"{task.horizon_steps} steps ({_value(task.horizon_steps * task.dt)} s)" if task.predicts
         else f"leads 0 .. {task.lead_steps} steps (0 .. {_value(task.lead_steps * task.dt)} s)" if task.forecasts
         else "none (estimate at the last observation)"),
        ("max_episode_steps", str(spec.max_episode_steps)),
        ("Scored", scored),
        ("Sea", f"`{task.sea_kind}`, {task.n_components} components, `info[\"sea\"]` of length {task.sea_size}"),
        ("Bayes-optimal oracle", "yes" if task.has_oracle else "no"),
    ]
    if task.design_sea:
        rows.append(("Sea model assumed", f"`{task.design_sea}` (a measured sea has no model)"))
    table = "\n".join(["| | |", "| --- | --- |", *(f"| {k} | {v} |" for k, v in rows)])
    prior = "\n".join(["| parameter | value |", "| --- | --- |",
                       *(f"| `{k}` | `{_value(v)}` |" for k, v in task.sea_prior.items())])
    body = {name: sections[name.lower()] for name in SECTIONS}
    body["Starting State"] += (f"\n\nThis id's sea, `{task.sea_kind}`: the public prior of its episodes "
                               f"(`task.sea_prior`):\n\n{prior}")
    parts = [f"# {env_id}\n", f"{sections['summary']}\n", table + "\n"]
    parts += [f"## {name}\n\n{text}\n" for name, text in body.items()]
    return "\n".join(parts)


def index_page(env_ids: list[str]) -> str:
    lines = ["# Environments\n",
             "Every registered id (`import ship_gym` registers them), in Gymnasium's sections, made from the "
             "env's docstring and its `TaskSpec` when the site is built.\n",
             "| id | family | observation | action | horizon (steps) | sea |", "| --- | --- | --- | --- | --- | --- |"]
    from ship_gym.task import task_of

    for env_id in env_ids:
        task = task_of(env_id)
        lines.append(f"| [{env_id}]({env_id}.md) | {task.family} | `{task.observation_shape}` | "
                     f"`{task.action_shape}` | {task.horizon_steps} | `{task.sea_kind}` |")
    lines += ["", "```{toctree}", ":hidden:", "", *env_ids, "```", ""]
    return "\n".join(lines)


def package_modules(package: str) -> list[str]:
    """The public modules of ``package``, itself first; ``ship_gym``'s without those of the other
    pages' packages."""
    root = importlib.import_module(package)
    names = [package] + sorted(m.name for m in pkgutil.walk_packages(root.__path__, package + ".")
                               if not any(part.startswith("_") for part in m.name.split(".")))
    others = [p for p in API_PACKAGES if p != package and p.startswith(package + ".")]
    return [n for n in names if not any(n == o or n.startswith(o + ".") for o in others)]


def api_page(package: str) -> str:
    lines = [f"# {package}\n", f"{API_PACKAGES[package]}\n"]
    for module in package_modules(package):
        lines += [f"## {module}\n", "```{eval-rst}", f".. automodule:: {module}", "   :ignore-module-all:", "```", ""]
    return "\n".join(lines)


def api_index() -> str:
    lines = ["# API reference\n", "Every public module, from its docstrings.\n"]
    lines += [f"* [{package}]({package}.md): {text}" for package, text in API_PACKAGES.items()]
    lines += ["", "```{toctree}", ":hidden:", "", *API_PACKAGES, "```", ""]
    return "\n".join(lines)


def write_pages_to(out: Path, pages: dict[str, str]) -> None:
    """``pages`` (file name: text) in ``out``, and no other page there."""
    out.mkdir(exist_ok=True)
    for stale in set(p.name for p in out.glob("*.md")) - set(pages):
        (out / stale).unlink()
    for name, text in pages.items():
        write_if_changed(out / name, text)


def write_if_changed(path: Path, text: str) -> None:
    """``text`` to ``path`` unless it holds it already; atomically, so that a build running at
    the same time never reads half a page."""
    if path.exists() and path.read_text(encoding="utf-8") == text:
        return
    partial = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    partial.write_text(text, encoding="utf-8")
    os.replace(partial, path)


def write_pages(app) -> None:
    import ship_gym  # noqa: F401  (registers the ids)
    from ship_gym.task import suite_ids

    env_ids = list(suite_ids())
    pages = {f"{env_id}.md": env_page(env_id, env_ids) for env_id in env_ids}
    pages["index.md"] = index_page(env_ids)
    write_pages_to(Path(app.srcdir) / OUT_DIR, pages)
    api = {f"{package}.md": api_page(package) for package in API_PACKAGES}
    api["index.md"] = api_index()
    write_pages_to(Path(app.srcdir) / API_DIR, api)


def setup(app):
    app.connect("builder-inited", write_pages)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
