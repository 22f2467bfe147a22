"""The documentation site builds with warnings as errors, and documents every public name."""

import importlib
import pkgutil
import subprocess
import sys
from pathlib import Path

import pytest

sphinx = pytest.importorskip("sphinx")

ROOT = Path(__file__).parent.parent
MODULES = ["params", "modes", "model", "sensors", "perturbation", "lmi", "estimation",
           "controllers", "registry", "interconnect", "stepping", "laws", "closedloop", "engine",
           "export",
           "delays", "analysis", "studies", "rig", "plots", "reproduction", "cli", "coursework"]


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    out = tmp_path_factory.mktemp("site")
    done = subprocess.run([sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b",
                           "html", str(ROOT / "docs"), str(out)], capture_output=True,
                          text=True)
    assert done.returncode == 0, done.stderr[-4000:]
    return out


@pytest.mark.slow
def test_every_public_name_is_in_the_site(site):
    from sphinx.util.inventory import InventoryFile

    with open(site / "objects.inv", "rb") as fh:
        inventory = InventoryFile.load(fh, "", lambda *parts: "/".join(parts))
    documented = {name for entries in inventory.values() for name in entries}
    assert {f"tlfmctl.{m}" for m in MODULES} <= documented
    # A name a module re-exports (a package's face, 0.2's paths) is documented where the
    # same object is documented: in its own module, or in the room that defines it.
    names = [f"tlfmctl.{m}" for m in MODULES]
    names += [f"{name}.{room.name}" for name in names
              if hasattr(importlib.import_module(name), "__path__")
              for room in pkgutil.iter_modules(importlib.import_module(name).__path__)]
    modules = {name: importlib.import_module(name) for name in names}
    missing = []
    for m in MODULES:
        module = importlib.import_module(f"tlfmctl.{m}")
        for name in module.__all__:
            obj = getattr(module, name)
            homes = [f"tlfmctl.{m}"] + [where for where, mod in modules.items()
                                        if vars(mod).get(name) is obj]
            if not any(f"{home}.{name}" in documented for home in homes):
                missing.append(f"tlfmctl.{m}.{name}")
    assert not missing


@pytest.mark.slow
def test_pages_and_notebooks_are_rendered(site):
    for page in ("index", "architecture", "model", "reproduction", "api",
                 "notebooks/02_stability_margins"):
        assert (site / f"{page}.html").exists(), page
    assert "state_feedback_margins" in (site / "api.html").read_text()
