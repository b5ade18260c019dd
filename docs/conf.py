"""
Sphinx configuration of the sb3-hacl documentation site: the Markdown pages of ``docs/`` as they
are (through MyST) and an API reference written by autodoc from the docstrings (``docs/api/``).

    python -m sphinx -W -b html docs docs/_build/html

Sphinx rather than mkdocs: SB3, sb3-contrib, rl-zoo3 and gymnasium publish Sphinx sites, so
intersphinx links our API to theirs, and the docstrings are already in Sphinx's ``:param:`` form.
"""

import os
import sys

sys.path.insert(0, os.path.abspath(".."))

from sb3_hacl._version import package_version  # after the path is set

project = "sb3-hacl"
author = "the sb3-hacl authors"
copyright = "2026, the sb3-hacl authors"
release = version = package_version()

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "sphinx.ext.viewcode",
]
root_doc = "site"
source_suffix = {".md": "markdown", ".rst": "restructuredtext"}
exclude_patterns = ["_build", "results/**/*.md"]  # the raw result reports are linked, not pages
myst_heading_anchors = 3
myst_enable_extensions = ["dollarmath"]

autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_default_options = {"members": True, "show-inheritance": True}
autodoc_mock_imports = ["ale_py", "gymnasium_robotics", "minigrid", "ray"]

html_theme = "furo"
html_title = f"sb3-hacl {release}"
