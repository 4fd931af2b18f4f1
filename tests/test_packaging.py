"""What the installed package says about itself: its files, version, commit and metadata."""

import importlib.metadata
import importlib.resources
import re
import shutil
import subprocess
import sys
import tarfile
import tomllib
import zipfile
from pathlib import Path

import pytest

from lim.core.base import version
from lim.core.cli.main import main

ROOT = Path(__file__).resolve().parents[1]
PREFIX = {"core": "lim.core", "data": "lim.data", "tui": "lim.tui"}
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())
COMMIT = re.compile(r"[0-9a-f]{40}(-dirty)?")


def head_of_this_checkout() -> str | None:
    """``git rev-parse HEAD`` of the checkout the tests run from, if they run from one."""
    if shutil.which("git") is None:
        return None
    proc = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--show-toplevel", "HEAD"],
                          capture_output=True, text=True)
    if proc.returncode != 0 or Path(proc.stdout.split()[0]).resolve() != ROOT:
        return None
    return proc.stdout.split()[1]


def test_every_package_is_installed():
    listed = set(PYPROJECT["tool"]["setuptools"]["packages"])
    found = set()
    for folder, pkg in PREFIX.items():
        for init in (ROOT / folder).rglob("__init__.py"):
            rel = init.parent.relative_to(ROOT / folder).parts
            found.add(".".join((pkg, *rel)))
    assert found - listed == set(), f"add to [tool.setuptools] packages: {sorted(found - listed)}"


PIP_INSTALL = re.compile(r"""pip install (?:-\S+ )*["']?([^\s"'`\[)]+)""")
"""What a ``pip install`` line installs: a path (``.``, ``".[test]"``) or a distribution."""


def pip_install_targets() -> dict[str, set[str]]:
    """Every ``pip install`` target of the README, the reference pages, the CLI's help texts
    and the library's messages (where a user reads one), by where it is."""
    import argparse

    from lim.core.cli.main import build_parser

    texts = {str(f.relative_to(ROOT)): f.read_text()
             for f in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md")),
                       *sorted(f for d in PREFIX for f in (ROOT / d).rglob("*.py"))]}
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    texts |= {f"lim-core {name} --help": " ".join(  # the texts themselves, not wrapped
        [p.description or "", p.epilog or "", *(a.help or "" for a in p._actions)])
        for name, p in sub.choices.items()}
    return {where: set(PIP_INSTALL.findall(" ".join(text.split())))
            for where, text in texts.items()}


def test_every_pip_install_names_the_distribution_or_a_path():
    name = PYPROJECT["project"]["name"]
    assert name == version.DISTRIBUTION == "ship-lim"  # "lim" is another project's
    found = pip_install_targets()
    wrong = {(where, t) for where, targets in found.items() for t in targets
             if not t.startswith(".") and t != name}
    assert wrong == set()
    named = {where for where, targets in found.items() if name in targets}
    assert {"lim-core sweep --help", "core/study/sweep.py", "docs/cli.md"} <= named
    assert f"`{name}`" in (ROOT / "README.md").read_text()  # its paths install the checkout


def test_the_version_has_one_source():
    assert "version" not in PYPROJECT["project"]
    assert PYPROJECT["project"]["dynamic"] == ["version"]
    assert PYPROJECT["tool"]["setuptools"]["dynamic"]["version"] == {
        "attr": "lim.core.base.version.__version__"}


def test_the_installed_metadata_carries_the_version_the_license_and_the_authors():
    meta = importlib.metadata.metadata(version.DISTRIBUTION)
    assert meta["Name"] == version.DISTRIBUTION
    assert meta["Version"] == version.__version__
    assert meta["License-Expression"] == "MIT"
    assert meta.get_all("License-File") == ["LICENSE"]
    assert meta["Author"] == "the lim developers"
    assert meta["Requires-Python"] == ">=3.11"
    assert "Typing :: Typed" in meta.get_all("Classifier")
    licence = [f for f in importlib.metadata.files(version.DISTRIBUTION) if f.name == "LICENSE"]
    assert licence and "MIT License" in licence[0].read_text()


@pytest.mark.parametrize("package", sorted(PREFIX.values()))
def test_py_typed_ships_with_each_package(package):
    assert importlib.resources.files(package).joinpath("py.typed").is_file()


def test_version_prints_the_version_and_the_commit(capsys):
    with pytest.raises(SystemExit) as end:
        main(["--version"])
    assert end.value.code == 0
    out = capsys.readouterr().out
    assert out == f"lim {version.__version__} (commit {version.commit()})\n"


def test_the_commit_is_the_checkouts_when_run_from_one():
    head = head_of_this_checkout()
    if head is None:
        pytest.skip("the tests do not run from a git checkout of lim")
    got = version.commit()
    assert COMMIT.fullmatch(got), got
    # an installed package carries the commit it was built from: in CI, this checkout's
    assert got.removesuffix("-dirty") == head


def test_a_copy_inside_some_other_repository_does_not_take_its_commit(tmp_path):
    if shutil.which("git") is None:
        pytest.skip("git is not installed")
    subprocess.run(["git", "init", "-q", str(tmp_path)], check=True)
    subprocess.run(["git", "-C", str(tmp_path), "-c", "user.name=t", "-c", "user.email=t@t",
                    "commit", "-q", "--allow-empty", "-m", "x"], check=True)
    copy = tmp_path / "venv" / "lim" / "core" / "base" / "version.py"
    copy.parent.mkdir(parents=True)
    copy.write_text("")
    assert version.checkout_commit(copy) is None
    assert version.checkout_commit(tmp_path / "no" / "version.py") is None


def test_the_sdist_and_its_wheel_ship_the_license_py_typed_and_the_commit(tmp_path):
    """``python -m build``: the sdist, then the wheel built from it, both stamped."""
    src = tmp_path / "src"
    shutil.copytree(ROOT, src, ignore=shutil.ignore_patterns(
        ".git", ".venv*", "build", "dist", "*.egg-info", "__pycache__", ".*_cache", "*.db",
        "snapshot_report.html", version.COMMIT_STAMP))
    git = ["git", "-C", str(src), "-c", "user.name=t", "-c", "user.email=t@t"]
    for args in (["init", "-q"], ["add", "-A"], ["commit", "-q", "-m", "x"]):
        subprocess.run([*git, *args], check=True)
    head = subprocess.run([*git, "rev-parse", "HEAD"], capture_output=True, text=True,
                          check=True).stdout.strip()
    proc = subprocess.run([sys.executable, "-m", "build", "--outdir", str(tmp_path / "dist"),
                           str(src)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    (sdist,) = (tmp_path / "dist").glob("*.tar.gz")
    with tarfile.open(sdist) as tar:
        base = f"ship_lim-{version.__version__}/"
        assert tar.extractfile(base + "core/base/_commit.txt").read().decode().strip() == head
        assert base + "LICENSE" in tar.getnames()
    (wheel,) = (tmp_path / "dist").glob("*.whl")
    with zipfile.ZipFile(wheel) as z:
        names = set(z.namelist())
        assert z.read("lim/core/base/_commit.txt").decode().strip() == head
        meta = z.read(f"ship_lim-{version.__version__}.dist-info/METADATA").decode()
    assert {"lim/core/py.typed", "lim/data/py.typed", "lim/tui/py.typed",
            f"ship_lim-{version.__version__}.dist-info/licenses/LICENSE"} <= names
    assert f"\nVersion: {version.__version__}\n" in meta
