"""Napoleon for functions and classes, not for attributes.

Napoleon reads the first line of an attribute's, a module constant's or a property's docstring
as ``type: description`` where it holds a colon; ship-gym's attribute docstrings are prose
("Every id: the ship ids, ...") and would lose their first clause to a "type" heading. This
extension loads ``sphinx.ext.napoleon`` and hands it every docstring but those.
"""

from __future__ import annotations

from sphinx.ext.napoleon import _process_docstring

PROSE = {"attribute", "data", "property"}


def napoleon_but_attributes(app, what, name, obj, options, lines) -> None:
    if what not in PROSE:
        _process_docstring(app, what, name, obj, options, lines)


def setup(app):
    app.setup_extension("sphinx.ext.napoleon")
    for listener in list(app.events.listeners["autodoc-process-docstring"]):
        if listener.handler is _process_docstring:
            app.disconnect(listener.id)
    app.connect("autodoc-process-docstring", napoleon_but_attributes)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
