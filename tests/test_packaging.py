"""loopgraph installs as exactly one package, ``loopgraph``, on a built wheel.

The wheel is built from the checkout (no dependencies, no network) and unpacked into a
temporary folder; a fresh interpreter started elsewhere then imports from it.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def _package_folders() -> list[str]:
    """``loopgraph.*`` names of every folder with an ``__init__.py`` under the three layers."""
    names = ["loopgraph"]
    for layer in ("frontend", "backend", "eval"):
        for init in sorted((REPO / layer).rglob("__init__.py")):
            names.append("loopgraph." + ".".join(init.parent.relative_to(REPO).parts))
    return sorted(names)


def test_pyproject_lists_every_package_folder():
    config = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]
    assert sorted(config["packages"]) == _package_folders()


@pytest.fixture(scope="module")
def wheel(tmp_path_factory: pytest.TempPathFactory) -> Path:
    # built from a copy, so that setuptools' build/ and egg-info never land in the checkout
    source, out = tmp_path_factory.mktemp("source"), tmp_path_factory.mktemp("wheel")
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(REPO / name, source / name)
    for name in ("loopgraph", "frontend", "backend", "eval"):
        shutil.copytree(REPO / name, source / name, ignore=shutil.ignore_patterns("__pycache__"))
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", str(out)]
        + [str(source)],
        check=True,
        capture_output=True,
    )
    (path,) = out.glob("loopgraph-*.whl")
    return path


def test_wheel_holds_one_top_level_package(wheel: Path):
    with zipfile.ZipFile(wheel) as archive:
        names = archive.namelist()
    top = {name.split("/")[0] for name in names}
    assert top == {"loopgraph", f"{wheel.name.split('-')[0]}-{wheel.name.split('-')[1]}.dist-info"}
    # every module of the three layers is in it, under loopgraph/
    for layer in ("frontend", "backend", "eval"):
        for source in (REPO / layer).rglob("*.py"):
            assert f"loopgraph/{source.relative_to(REPO).as_posix()}" in names
    # data files the code reads at run time
    assert "loopgraph/frontend/evidence/calibration.toml" in names


def test_installed_wheel_imports_loopgraph_only(wheel: Path, tmp_path: Path):
    site = tmp_path / "site"
    with zipfile.ZipFile(wheel) as archive:
        archive.extractall(site)
    code = (
        "import importlib, sys\n"
        # the editable install of the checkout must not answer for the unpacked wheel
        "sys.meta_path[:] = [f for f in sys.meta_path if 'Editable' not in type(f).__name__"
        " and 'Editable' not in getattr(f, '__name__', '')]\n"
        f"sys.path.insert(0, {str(site)!r})\n"
        "import loopgraph, loopgraph.frontend.types, loopgraph.backend.pipeline, loopgraph.eval.cli\n"
        f"assert loopgraph.__file__.startswith({str(site)!r}), loopgraph.__file__\n"
        "assert loopgraph.eval.cli.__file__.startswith(" + repr(str(site)) + ")\n"
        "for name in ('frontend', 'backend', 'eval'):\n"
        "    try:\n"
        "        importlib.import_module(name)\n"
        "    except ImportError:\n"
        "        continue\n"
        "    raise SystemExit(f'{name} is importable')\n"
        "print('ok')\n"
    )
    result = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "ok"
