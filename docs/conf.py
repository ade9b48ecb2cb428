"""Sphinx configuration of the rbc_ngs documentation (`make docs` → docs/_build/html)."""
import importlib
import runpy
from pathlib import Path

from sphinx.util import logging

import rbc_ngs

logger = logging.getLogger(__name__)

project = "rbc_ngs"
copyright = "rbc_ngs contributors"
release = version = rbc_ngs.__version__

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.napoleon",
    "sphinx.ext.mathjax",
    "sphinx-mathjax-offline",  # MathJax 3 served from _static: the formulas render offline too
    "sphinxarg.ext",
    "myst_nb",
]

# tutorials/ is a link to ../tutorials; everything under it but the notebooks is output
# validation/results/ holds the benchmarks' pages, included by the pages of validation/
exclude_patterns = ["_build", "figures", "tutorials/*/**", "tutorials/*.md", "validation/results"]

# -- API: one page per module of rbc_ngs (autosummary, recursive) --------------------------------
autosummary_generate = True
autosummary_imported_members = False
autodoc_default_options = {"members": True, "show-inheritance": True}
autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_typehints_format = "short"
napoleon_numpy_docstring = True
napoleon_google_docstring = False
# A reference to a name of rbc_ngs that does not exist fails the build (-W); other libraries'
# names in signatures are not linked (no intersphinx: the build runs offline).
nitpicky = True
nitpick_ignore_regex = [(r"py:.*", r"^(?!rbc_ngs\b).*")]

# -- notebooks (myst-nb): executed once, cached; a failing cell fails the build ------------------
nb_execution_mode = "cache"
nb_execution_cache_path = str(Path(__file__).parent / "_build" / ".jupyter_cache")
nb_execution_in_temp = True
nb_execution_timeout = 600
# a failing notebook is a warning, so -W fails the build at its end with every failure reported
nb_execution_raise_on_error = False
nb_execution_show_tb = True
myst_enable_extensions = ["dollarmath", "amsmath", "colon_fence"]
myst_heading_anchors = 3

# -- figures: each docs/figures/NAME.py has figure() → _build/figures/NAME.png ------------------
def _draw_figures(app):
    out = Path(app.srcdir) / "_build" / "figures"
    out.mkdir(parents=True, exist_ok=True)
    for script in sorted((Path(app.srcdir) / "figures").glob("*.py")):
        namespace = runpy.run_path(str(script))
        namespace["figure"]().savefig(out / f"{script.stem}.png", dpi=110)


def _check_results_included(app):
    """Every results page of the benchmarks (docs/validation/results/NAME.md) is included by a
    page of docs/validation/."""
    validation = Path(app.srcdir) / "validation"
    pages = "".join(p.read_text() for p in validation.glob("*.md"))
    for results in sorted((validation / "results").glob("*.md")):
        if f"{{include}} results/{results.name}" not in pages:
            logger.warning(f"docs/validation/results/{results.name} is not included in the "
                           "documentation: add a page docs/validation/NAME.md with an "
                           f"{{include}} results/{results.name}")


def _resolve_reexport(app, env, node, contnode):
    """A reference to a name that a package re-exports (``rbc_ngs.electric.MembraneFields``)
    resolves to its page in the module that defines it (``rbc_ngs.electric.fields``)."""
    target = node.get("reftarget", "")
    if node.get("refdomain") != "py" or not target.startswith("rbc_ngs."):
        return None
    parts = target.split(".")
    for split in range(len(parts) - 1, 0, -1):  # the longest importable prefix, then attributes
        try:
            obj = importlib.import_module(".".join(parts[:split]))
            break
        except ImportError:
            continue
    try:
        for name in parts[split:]:
            obj = getattr(obj, name)
        canonical = f"{obj.__module__}.{obj.__qualname__}"
    except AttributeError:
        return None
    if canonical == target:
        return None
    return env.domains["py"].resolve_xref(env, node["refdoc"], app.builder, node["reftype"],
                                          canonical, node, contnode)


def setup(app):
    app.connect("missing-reference", _resolve_reexport)
    app.connect("builder-inited", _draw_figures)
    app.connect("builder-inited", _check_results_included)


html_theme = "pydata_sphinx_theme"
html_title = "rbc_ngs"
html_theme_options = {"show_toc_level": 2, "navigation_with_keys": False}
templates_path = ["_templates"]
