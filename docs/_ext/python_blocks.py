"""A Sphinx extension that makes every Python code block of the site a test of ``-b doctest``.

A fenced block of language ``python`` (or ``py``) becomes a ``testcode`` block of its page's
``default`` group, as if written with ``sphinx.ext.doctest``'s ``testcode`` directive: the blocks
of a page run in order in one namespace, and the build fails on an exception. What such a block
prints is not compared (it has no ``testoutput``): it runs with its output discarded. A block
that shows a session (``>>>``) is a ``doctest`` block and checks its output too. So no Python
code on the site goes untested, and a page's example shows what it does.
"""

from __future__ import annotations

from docutils import nodes

PYTHON = {"python", "py", "python3"}


def mark_python_blocks(app, doctree) -> None:
    for node in doctree.findall(nodes.literal_block):
        if "testnodetype" in node or node.get("language") not in PYTHON:
            continue
        session = node.astext().lstrip().startswith(">>>")
        node["testnodetype"] = "doctest" if session else "testcode"
        if not session:  # run in the group's namespace, its prints discarded
            node["test"] = ("import contextlib as _contextlib, io as _io\n"
                            "with _contextlib.redirect_stdout(_io.StringIO()):\n"
                            f"    exec(compile({node.astext()!r}, {app.env.docname + '.md'!r}, 'exec'))\n")
        node["groups"] = ["default"]
        node["options"] = {}
        if session:
            node["language"] = "pycon"


def setup(app):
    app.connect("doctree-read", mark_python_blocks)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
