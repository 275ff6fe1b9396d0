"""Sphinx configuration of rectify's API reference (built from the numpydoc docstrings).

Build it with ``python -m sphinx -W -b html docs docs/_build/html``; ``-W`` makes every warning an error.
"""

from __future__ import annotations

import rectify

project = "rectify"
author = "rectify developers"
release = version = rectify.__version__
extensions = ["sphinx.ext.autodoc", "numpydoc", "myst_parser"]
source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
exclude_patterns = ["_build"]
autodoc_default_options = {"members": True}
autodoc_typehints = "none"  # the numpydoc sections carry shapes and units
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
# cross-references to other projects are not resolved offline
nitpicky = False
html_theme = "alabaster"
