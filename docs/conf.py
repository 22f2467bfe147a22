"""Sphinx configuration of the tlfmctl documentation site.

Build: ``pip install -e ".[docs]"`` then ``sphinx-build -W -b html docs docs/_build/html``
(the test suite does this, warnings as errors: tests/test_docs.py).
"""

import shutil
import sys
from pathlib import Path

HERE = Path(__file__).parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))

import tlfmctl  # noqa: E402

project = "tlfmctl"
author = "the tlfmctl developers"
copyright = "2026, the tlfmctl developers"
release = tlfmctl.__version__
version = ".".join(release.split(".")[:2])

extensions = ["sphinx.ext.autodoc", "numpydoc", "myst_nb"]
source_suffix = {".rst": "restructuredtext", ".md": "myst-nb", ".ipynb": "myst-nb"}
exclude_patterns = ["_build", "reproduction/report.md", "rig/rig_report.md", "Thumbs.db",
                    ".DS_Store"]
root_doc = "index"

# The notebooks are committed with the outputs of a fresh run (notebooks/build.py) and
# the tests execute them again; the site renders them as they are.
nb_execution_mode = "off"
myst_heading_anchors = 3

autodoc_member_order = "bysource"
autodoc_default_options = {"members": True, "show-inheritance": True}
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False

html_theme = "alabaster"
html_title = f"tlfmctl {release}"


def _copy_notebooks(app):
    """Sphinx reads only its source folder: take the notebooks in from ../notebooks."""
    target = HERE / "notebooks"
    target.mkdir(exist_ok=True)
    for path in sorted((ROOT / "notebooks").glob("*.ipynb")):
        shutil.copy2(path, target / path.name)


def setup(app):
    app.connect("builder-inited", _copy_notebooks)
