"""Sphinx configuration of the hipslip-casadi documentation (built in the test suite with -n -W: every
cross-reference resolves, every warning is an error)."""

import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "_ext"))
sys.path.insert(0, os.path.dirname(HERE))  # the checkout's package, when it is not installed

import hipslip_casadi  # noqa: E402

project = "hipslip-casadi"
author = "hipslip-casadi contributors"
copyright = "the hipslip-casadi contributors (MIT licence)"
release = version = hipslip_casadi.__version__

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "sphinx.ext.mathjax",
    "hipslip_docs",
]
source_suffix = {".md": "markdown"}
master_doc = "index"
exclude_patterns = ["_build", "README*"]
myst_enable_extensions = ["dollarmath"]
myst_heading_anchors = 3

# the numpydoc docstrings of the package, read by napoleon
napoleon_google_docstring = False
napoleon_numpy_docstring = True
napoleon_use_rtype = False
autodoc_member_order = "bysource"
autodoc_typehints = "description"
# The API page lists its sections in the page contents, not its ~1,300 documented objects: that list was
# unreadable and copying it into every page's navigation was a third of the build.
toc_object_entries = False
# every documented public name of a module, in __all__ or not: docstrings refer to module constants
autodoc_default_options = {"members": True, "ignore-module-all": True, "show-inheritance": False}
# every cross-reference must resolve (tests/test_docs.py builds with -n -W)
nitpicky = True
# The only warnings not raised, each a Sphinx limitation rather than a defect of the docs: the plain type
# words of numpydoc type lines, which Sphinx reads word by word as class names, and the names of other
# libraries, which only intersphinx could resolve (the build runs offline, so it has no inventories).
# Never the package's own names: those must resolve to an entry of api.md.
nitpick_ignore_regex = [
    # a numpydoc type line read word by word: "optional", a choice {"a", "b"}, a size "4", a shape "(n, p)"
    ("py:class", r'optional|\{.*|.*\}|"[^"]*"|\d+|\d+ floats|more floats|\d+ str|n|p|n \+ 1'),
    ("py:class", r"array_like|ndarray|complex ndarray|sequence|mapping|iterable|callable|hashable|path"),
    # other libraries' names (no intersphinx: the build runs offline)
    ("py:class", r"(numpy|np|os|pathlib|re|types|casadi|ca|casadi\.casadi|matplotlib\.figure|distributed|collections\.abc|pandas|xarray)\.\w+"),
    ("py:class", r"Path|Figure|Decimal|Fraction|casadi expressions?"),
    ("py:func", r"float|isinstance|(math|time)\.\w+"),
]

html_theme = "furo"
html_title = f"hipslip-casadi {release}"
html_static_path = ["_static"]
html_css_files = ["wide.css"]  # a text column wide enough for the examples' 100-column code
