"""Sphinx configuration of the uwmanip-gym site: ``make docs`` builds it into docs/_build/html with warnings as
errors. Sphinx with MyST (Markdown pages, the notebooks through MyST-NB from their committed outputs) and the furo
theme; the API reference from the Google-style docstrings (autodoc + napoleon); the pages of the env ids, robots
and API modules are generated at build time by the local extension docs/_ext/uwdocs."""

from __future__ import annotations

import os
import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
ROOT = DOCS.parent
sys.path.insert(0, str(ROOT))                 # the packages of this checkout, not another installed copy
sys.path.insert(0, str(DOCS / "_ext"))
os.environ.setdefault("MPLBACKEND", "Agg")

import uwmanip_gym  # noqa: E402

from uwdocs import mathjax_source  # noqa: E402

project = "uwmanip-gym"
author = "uwmanip-gym contributors"
copyright = "2026, uwmanip-gym contributors"
release = uwmanip_gym.__version__
version = release

extensions = [
    "myst_nb",                  # MyST Markdown pages and .ipynb notebooks (includes myst_parser)
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "uwdocs",
]

# -- sources ----------------------------------------------------------------------------------------------------
source_suffix = {".md": "myst-nb", ".ipynb": "myst-nb"}
root_doc = "index"
exclude_patterns = [
    "_build", "_ext", "Thumbs.db", ".DS_Store",
    # included into results/index.md, or generated from results.json there, rather than pages of their own
    "results/rl/summary.md", "results/compare/report.md", "results/alpha5/results.md",
]

# -- MyST -------------------------------------------------------------------------------------------------------
myst_enable_extensions = ["dollarmath", "colon_fence", "attrs_inline"]
myst_heading_anchors = 4        # GitHub's heading slugs, so links such as model.md#12-ocean-physics-opt-in resolve
myst_url_schemes = ["http", "https", "mailto"]
nb_execution_mode = "off"       # the notebooks render their committed outputs; nothing runs at build time
nb_merge_streams = True

# -- autodoc ----------------------------------------------------------------------------------------------------
autodoc_member_order = "bysource"
autodoc_typehints = "signature"
autodoc_default_options = {"show-inheritance": True}
autodoc_inherit_docstrings = False   # a method without its own docstring is not listed (not Gymnasium's text)
napoleon_google_docstring = True
napoleon_numpy_docstring = False
napoleon_use_ivar = True        # Attributes: as field lists (a dataclass's fields are documented once)

# -- checks -----------------------------------------------------------------------------------------------------
# Every internal link and anchor is checked: MyST reports a link to a missing page, file or heading, Sphinx a
# missing {ref}/{doc} target (tests/test_docs_site.py also checks every href and #anchor of the built pages).
# External links are not checked (CI has no network). nitpicky stays off: a Python cross-reference that finds no
# documented object (numpy.ndarray, pathlib.Path, module constants without a doc comment: about 360 today) is
# shown as code without a link, never as a broken link. No warning is suppressed; the docstrings reST cannot
# read are listed in docs/_ext/uwdocs/docstrings.py (PREFORMATTED) and shown as preformatted text.
suppress_warnings: list[str] = []

# -- HTML -------------------------------------------------------------------------------------------------------
html_theme = "furo"
html_title = f"uwmanip-gym {release}"
html_static_path = ["_static"]
html_css_files = ["uwdocs.css"]
html_last_updated_fmt = None
html_show_sourcelink = False
html_copy_source = False
_mathjax = mathjax_source()
if _mathjax is not None:
    mathjax_path = "mathjax/tex-chtml.js"        # copied into _static by the uwdocs extension: no CDN
