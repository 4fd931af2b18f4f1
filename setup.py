"""The build's one step beyond pyproject.toml: the git commit stamped into the package.

An installed lim cannot ask git which commit it was built from, so the build writes it beside
``lim/core/base/version.py`` (and into an sdist, for the wheel built from it); an editable
install asks git at run time instead. See ``lim.core.base.version.commit``.
"""

import importlib.util
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py
from setuptools.command.sdist import sdist

VERSION_FILE = Path(__file__).resolve().parent / "core" / "base" / "version.py"


def _version_module():
    spec = importlib.util.spec_from_file_location("_lim_version", VERSION_FILE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _write_stamp(folder):
    version = _version_module()
    commit = version.commit()
    if commit != "unknown":
        Path(folder, version.COMMIT_STAMP).write_text(commit + "\n", encoding="ascii")


class BuildPy(build_py):
    def run(self):
        super().run()
        if not getattr(self, "editable_mode", False):
            _write_stamp(Path(self.build_lib, "lim", "core", "base"))


class Sdist(sdist):
    def make_release_tree(self, base_dir, files):
        super().make_release_tree(base_dir, files)
        _write_stamp(Path(base_dir, "core", "base"))


setup(cmdclass={"build_py": BuildPy, "sdist": Sdist})
