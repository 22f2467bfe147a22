"""The package's layout: every import points up the list in docs/architecture.md, the map
names every module, and the built wheel installs and runs outside the source tree."""

import ast
import importlib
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


def _imports(path, inside=None):
    """tlfmctl modules a file imports at its top level (deprecation shims in functions
    excepted: they import downstream on purpose, lazily, for one release). In a
    subpackage (`inside` its name), ``from .x`` is a room of it (returned as
    "package.x") and ``from ..x`` a module of tlfmctl."""
    tree = ast.parse(path.read_text())
    found = set()
    top = 1 if inside is None else 2
    for node in tree.body:
        if not isinstance(node, ast.ImportFrom):
            continue
        if inside is not None and node.level == 1:
            found.update(f"{inside}.{node.module.split('.')[0]}" if node.module else
                         f"{inside}.{alias.name}" for alias in node.names)
        elif node.level == top:
            if node.module:
                found.add(node.module.split(".")[0])
            else:  # `from . import x`: a module, or a name of the package's __init__
                found.update(alias.name if alias.name in LAYERS else "__init__"
                             for alias in node.names)
    return found


def _rooms(package):
    """A subpackage's rooms in their order in docs/architecture.md (its row lists them)."""
    row = re.search(rf"^\| (?:`[a-z_]+`, )*`{package}`(?:, `[a-z_]+`)* \|.*Its rooms.*$",
                    ARCHITECTURE, flags=re.M)
    assert row, f"docs/architecture.md does not describe the package {package}"
    cell = row.group(0).split("Its rooms", 1)[1].split(" | ", 1)[0]
    return re.findall(r"`([a-z_]+)`", re.sub(r"\([^()]*\)", "", cell))


SUBPACKAGES = sorted(p.parent.name for p in PACKAGE.glob("*/__init__.py"))


def test_the_map_names_every_module():
    modules = {p.stem for p in PACKAGE.glob("*.py") if p.stem != "__init__"}
    modules |= set(SUBPACKAGES)
    assert modules == set(LAYERS), f"docs/architecture.md misses {modules - set(LAYERS)}"
    for package in SUBPACKAGES:
        rooms = {p.stem for p in (PACKAGE / package).glob("*.py") if p.stem != "__init__"}
        assert rooms == set(_rooms(package)), (
            f"docs/architecture.md's rooms of {package} are {_rooms(package)}, the "
            f"package holds {sorted(rooms)}")


def _files(module):
    if module in SUBPACKAGES:
        return [(path, module) for path in sorted((PACKAGE / module).glob("*.py"))]
    return [(PACKAGE / f"{module}.py", None)]


@pytest.mark.parametrize("module", sorted(LAYERS))
def test_imports_point_one_way(module):
    for path, inside in _files(module):
        for imported in _imports(path, inside) - {"__init__"}:
            if "." in imported:  # a room of the same package: one listed before it
                rooms = _rooms(inside)
                room = imported.split(".")[1]
                assert path.stem == "__init__" or rooms.index(room) < rooms.index(path.stem), (
                    f"tlfmctl.{inside}.{path.stem} imports its sibling {room}, which is not "
                    "before it in docs/architecture.md")
                continue
            assert LAYERS[imported] < LAYERS[module], (
                f"tlfmctl.{module} ({path.name}) imports tlfmctl.{imported}, which is below "
                "it in docs/architecture.md")


def test_the_wheel_lists_every_subpackage():
    text = (ROOT / "pyproject.toml").read_text()
    for package in SUBPACKAGES:
        assert f'"tlfmctl.{package}"' in text, f"pyproject.toml does not ship tlfmctl.{package}"


@pytest.mark.slow
def test_the_wheel_installs_in_a_fresh_venv_and_runs(tmp_path):
    """Not editable mode: build the wheel, install it into a new virtual environment
    that sees this one's packages (a path file, whose own path files are not read: not
    this tree's editable install), `pip check` that its declared dependencies are met
    there, run `tlfmctl info` from outside the tree. (Installing the dependencies afresh
    took 90 s of the suite; what they are is checked all the same.)"""
    import sysconfig

    wheels = tmp_path / "wheels"
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w",
                    str(wheels), str(ROOT)], check=True)
    (wheel,) = wheels.glob("tlfmctl-*.whl")
    env_dir = tmp_path / "env"
    venv.create(env_dir, with_pip=True)
    bindir = env_dir / ("Scripts" if os.name == "nt" else "bin")
    site = subprocess.run([str(bindir / "python"), "-c", "import sysconfig; "
                           "print(sysconfig.get_paths()['purelib'])"], check=True,
                          capture_output=True, text=True).stdout.strip()
    (Path(site) / "outer.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    subprocess.run([str(bindir / "python"), "-m", "pip", "install", "-q", "--no-deps",
                    str(wheel)], check=True)
    checked = subprocess.run([str(bindir / "python"), "-m", "pip", "check"],
                             capture_output=True, text=True)
    assert checked.returncode == 0, checked.stdout + checked.stderr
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


def _rehomed_methods():
    """Methods with examples of the public classes a package's face re-homes
    (`tlfmctl._faces.own_public_classes`): pytest's doctest finder skips them in the
    room (the class's ``__module__`` is the face's) and in the face (the function's
    globals are the room's), so they run here, in the face's namespace."""
    import inspect

    found = []
    for pkg in ("lmi", "closedloop", "studies", "rig", "reproduction"):
        face = importlib.import_module(f"tlfmctl.{pkg}")
        for name in face.__all__:
            cls = getattr(face, name)
            if not (isinstance(cls, type) and cls.__module__ == face.__name__):
                continue
            for attr, value in vars(cls).items():
                func = value.fget if isinstance(value, property) else getattr(
                    value, "__func__", value)
                if inspect.isfunction(func) and ">>>" in (func.__doc__ or ""):
                    found.append((face, f"{name}.{attr}", func))
    return found


@pytest.mark.parametrize("face, name, func", _rehomed_methods(),
                         ids=[n for _, n, _ in _rehomed_methods()])
def test_the_examples_of_rehomed_classes_methods_run(face, name, func):
    import doctest

    namespace = dict(vars(face))
    namespace.update(vars(importlib.import_module(func.__module__)))
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    for test in doctest.DocTestFinder(recurse=False).find(func, name, globs=namespace):
        runner.run(test)
    assert runner.failures == 0 and runner.tries > 0, f"{name}: {runner.failures} failed"
