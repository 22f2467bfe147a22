"""Every notebook runs top to bottom from a fresh kernel, headless.

How fast is measured in benchmarks/, not here: the per-cell timeout is a hang guard. At
120 s it failed notebook 07 on a machine of the project's kind where its digital design
cell takes 157 s alone (61 s where it was written); the notebooks' speed is issue 21's."""

import re
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")

CELL_TIMEOUT = 900
"""Seconds a cell may run before the notebook counts as hung: the slowest cell seen took
157 s alone and its notebook 371 s in the suite on two workers (this machine's kind)."""

NOTEBOOKS = sorted((Path(__file__).parent.parent / "notebooks").glob("*.ipynb"))


def test_all_notebooks_are_here():
    names = {p.name for p in NOTEBOOKS}
    assert {"01_reproduce_paper.ipynb", "02_stability_margins.ipynb",
            "03_pole_placement_baseline.ipynb", "04_coursework.ipynb",
            "04_coursework_solutions.ipynb", "05_digital_control.ipynb",
            "06_rig_validation.ipynb", "07_output_feedback.ipynb"} <= names


def _run(path):
    nb = nbformat.read(path, as_version=4)
    client = nbclient.NotebookClient(nb, timeout=CELL_TIMEOUT, kernel_name="python3",
                                     resources={"metadata": {"path": str(path.parent)}})
    client.execute()
    return nb


def _stream(nb, name=None):
    return "".join(o.get("text", "") for c in nb.cells if c.cell_type == "code"
                   for o in c.get("outputs", []) if o.get("output_type") == "stream"
                   and (name is None or o.get("name") == name))


@pytest.mark.slow
@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_notebook_executes(path):
    nb = _run(path)   # nbclient raises CellExecutionError on any failing cell
    text = _stream(nb)
    assert "DeprecationWarning" not in _stream(nb, "stderr")   # the notebooks use 0.2 names
    if path.name == "04_coursework_solutions.ipynb":
        assert text.count("correct:") == 5 and "not yet" not in text
    if path.name == "04_coursework.ipynb":
        assert text.count("not answered yet") == 5   # runs unfilled, no errors
    if path.name == "06_rig_validation.ipynb":   # the synthetic fit found its arm again
        found = {k: float(v) for k, v in re.findall(r"'(\w+_scale_1)': ([0-9.]+)", text)}
        assert found == pytest.approx({"rigidity_scale_1": 0.6, "torque_scale_1": 0.8},
                                      rel=0.01), found
