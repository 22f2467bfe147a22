"""The package's layout: every import points up the list in docs/architecture.md, the map
names every module, and the built wheel installs and runs outside the source tree."""

import ast
import os
import re
import subprocess
import sys
import venv
from pathlib import Path

import pytest

ROOT = Path(__file__).parent.parent
PACKAGE = ROOT / "tlfmctl"
ARCHITECTURE = (ROOT / "docs" / "architecture.md").read_text()
ORDER = re.findall(r"^\| `([a-z_]+)`(?:, `([a-z_]+)`)?(?:, `([a-z_]+)`)? \|", ARCHITECTURE,
                   flags=re.M)
LAYERS = {name: rank for rank, names in enumerate(ORDER) for name in names if name}


def _imports(path):
    """tlfmctl modules a file imports at its top level (deprecation shims in functions
    excepted: they import downstream on purpose, lazily, for one release)."""
    tree = ast.parse(path.read_text())
    found = set()
    for node in tree.body:
        if isinstance(node, ast.ImportFrom) and node.level == 1:
            if node.module:
                found.add(node.module.split(".")[0])
            else:  # `from . import x`: a module, or a name of the package's __init__
                found.update(alias.name if alias.name in LAYERS else "__init__"
                             for alias in node.names)
    return found


def test_the_map_names_every_module():
    modules = {p.stem for p in PACKAGE.glob("*.py") if p.stem != "__init__"}
    assert modules == set(LAYERS), f"docs/architecture.md misses {modules - set(LAYERS)}"


@pytest.mark.parametrize("module", sorted(LAYERS))
def test_imports_point_one_way(module):
    for imported in _imports(PACKAGE / f"{module}.py") - {"__init__"}:
        assert LAYERS[imported] < LAYERS[module], (
            f"tlfmctl.{module} imports tlfmctl.{imported}, which is below it in "
            "docs/architecture.md")


@pytest.mark.slow
def test_the_wheel_installs_in_a_fresh_venv_and_runs(tmp_path):
    """Not editable mode: build the wheel, install it (and its dependencies, from pip's
    cache) into a new virtual environment, run `tlfmctl info` from outside the tree."""
    wheels = tmp_path / "wheels"
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w",
                    str(wheels), str(ROOT)], check=True)
    (wheel,) = wheels.glob("tlfmctl-*.whl")
    env_dir = tmp_path / "env"
    venv.create(env_dir, with_pip=True)
    bindir = env_dir / ("Scripts" if os.name == "nt" else "bin")
    subprocess.run([str(bindir / "python"), "-m", "pip", "install", "-q", str(wheel)],
                   check=True)
    done = subprocess.run([str(bindir / "tlfmctl"), "info"], cwd=tmp_path, check=True,
                          capture_output=True, text=True)
    assert "natural frequencies at rest" in done.stdout and "2.671" in done.stdout
    where = subprocess.run([str(bindir / "python"), "-c",
                            "import tlfmctl; print(tlfmctl.__file__)"], cwd=tmp_path,
                           check=True, capture_output=True, text=True).stdout
    assert str(env_dir) in where and str(ROOT) not in where
    # the measured rig run ships inside the wheel, with its notice
    shipped = subprocess.run([str(bindir / "python"), "-c",
                              "from tlfmctl.rig import load_run; r = load_run("
                              "'quanser_2dsfl_fsf'); print(len(r.t), r.source)"],
                             cwd=tmp_path, check=True, capture_output=True, text=True).stdout
    assert shipped.startswith("9719 ") and str(env_dir) in shipped
