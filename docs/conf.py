"""Sphinx configuration of the ancf_petsc documentation (scripts/docs builds it; scripts/test
builds it with warnings as errors, so a broken link or a missing page fails CI)."""
import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
sys.path.insert(0, str(DOCS / "_ext"))

project = "ancf_petsc"
author = "the ancf_petsc developers"
copyright = "2026, the ancf_petsc developers"

extensions = [
    "myst_parser",              # the pages are Markdown (MyST), as the README and bench/ tables
    "sphinx.ext.autodoc",       # the API reference from the docstrings
    "sphinx.ext.mathjax",
    "ancf_docs",                # generated pages: the analysis keys, the benchmark tables (docs/_ext)
]
myst_enable_extensions = ["dollarmath", "colon_fence"]
myst_heading_anchors = 3
source_suffix = {".md": "markdown"}
exclude_patterns = ["_build", "figures/README.md"]
root_doc = "index"
html_theme = "alabaster"
html_static_path: list[str] = []
autodoc_member_order = "bysource"
autodoc_typehints = "description"
# the benchmark tables quote their own headings; their pages hold them whole
suppress_warnings = ["myst.header"]
