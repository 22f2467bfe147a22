"""The README's tour runs as written and prints what its comments say."""

import contextlib
import io
import re
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

README = (Path(__file__).parent.parent / "README.md").read_text()


def test_readme_opens_with_the_two_commands():
    first = re.search(r"```\n(.*?)```", README, re.S).group(1).strip().splitlines()
    assert first[0].endswith("pip install -e . && tlfmctl reproduce --out out")
    assert first[1].endswith('pip install -e ".[test]" && python -m pytest')


def test_the_tour_prints_what_it_says():
    tour = re.findall(r"```python\n(.*?)```", README, re.S)[0]
    expected = [line.split("#")[-1].strip() for line in tour.splitlines()
                if line.startswith("print(") and "#" in line]
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(tour, "README.md", "exec"), {})
    assert out.getvalue().splitlines() == expected == ["Solved True True", "True"]
