"""A failing test is reported as a failure, on any number of workers (issue 19)."""

from pathlib import Path

pytest_plugins = ["pytester"]

ROOT = Path(__file__).resolve().parent.parent


def test_a_failure_with_picos_objects_in_its_traceback_is_reported_under_xdist(pytester):
    # the failing frame holds a PICOS constraint as an argument: its repr is a GlStr that
    # does not unpickle, which made the worker's report crash the controller before
    pytester.makeconftest((ROOT / "conftest.py").read_text())
    pytester.makepyfile(test_inner='''
import picos

def check(constraint):
    assert constraint is None

def test_fails_with_a_picos_argument():
    x = picos.RealVariable("x", 2)
    check(picos.Problem().add_constraint(x >= 1))

def test_passes():
    assert True
''')
    result = pytester.runpytest_subprocess("-n", "2", "-p", "xdist", "-o", "addopts=")
    result.assert_outcomes(passed=1, failed=1)
    assert "INTERNALERROR" not in result.stdout.str()
    assert "constraint is None" in result.stdout.str()
