"""lim.core's declared public API: every name loads, carries a numpydoc Examples section, and
its examples run as written (doctest); importing lim.core loads none of them."""

from __future__ import annotations

import doctest
import subprocess
import sys

import pytest

import lim.core
from lim.core.base import input_file, output_file

PUBLIC = [n for n in lim.core.__all__ if n != "__version__"]


def test_the_public_api_is_small_and_every_name_loads():
    assert 10 <= len(PUBLIC) <= 15
    for name in PUBLIC:
        assert getattr(lim.core, name).__name__ == name
    with pytest.raises(AttributeError, match="no attribute 'Store'"):
        lim.core.Store  # noqa: B018 - the store is lim.data's


def test_importing_lim_core_loads_no_stage():
    code = ("import sys, lim.core\n"
            "print(sorted(m for m in sys.modules if m.startswith('lim.core.')))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert eval(proc.stdout) == ["lim.core.base", "lim.core.base.version"]


def _examples(obj) -> list[doctest.DocTest]:
    finder = doctest.DocTestFinder(recurse=False)
    return [t for t in finder.find(obj, obj.__name__) if t.examples]


@pytest.mark.parametrize("name", PUBLIC)
def test_each_entry_point_has_examples_that_run(name):
    obj = getattr(lim.core, name)
    assert "Examples\n    --------" in (obj.__doc__ or ""), f"{name}: no numpydoc Examples"
    tests = _examples(obj)
    assert tests, f"{name}: its Examples section has no example"
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    for test in tests:
        runner.run(test)
    assert runner.summarize(verbose=False).failed == 0, f"{name}: an example fails"


def test_the_output_file_examples_run():
    failed, tried = doctest.testmod(output_file, optionflags=doctest.ELLIPSIS)
    assert tried > 0 and failed == 0


def test_the_bounded_input_examples_run():
    failed, tried = doctest.testmod(input_file, optionflags=doctest.ELLIPSIS)
    assert tried > 0 and failed == 0
