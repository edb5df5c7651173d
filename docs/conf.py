"""Sphinx configuration of the ship-gym site: ``sphinx-build -W -b html docs docs/_build/html``
(``pip install 'ship-gym[docs]'``); ``-b doctest`` runs the pages' code."""

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))  # the checkout's packages, installed or not
sys.path.insert(0, str(HERE / "_ext"))

import ship_gym  # noqa: E402  (registers the ids the env pages list)

project = "ship-gym"
author = "the ship-gym authors"
copyright = author  # the MIT licence's holders
release = version = ship_gym.__version__

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "prose_attributes",  # sphinx.ext.napoleon, but not on attribute docstrings
    "sphinx.ext.doctest",
    "sphinx.ext.mathjax",
    "generated_pages",
    "python_blocks",
]

source_suffix = {".md": "markdown", ".rst": "restructuredtext"}
exclude_patterns = ["_build", "_ext"]
root_doc = "index"

myst_enable_extensions = ["dollarmath", "amsmath", "colon_fence"]
myst_heading_anchors = 4  # the pages link to their own sections as #section-name

autodoc_default_options = {"members": True, "show-inheritance": False}
autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_inherit_docstrings = False  # the envs' step/reset docstrings are Gymnasium's, in another markup
napoleon_google_docstring = True
napoleon_numpy_docstring = True

doctest_global_setup = """
import numpy as np
import gymnasium as gym
import ship_gym
"""

html_theme = "furo"
html_title = f"ship-gym {release}"
