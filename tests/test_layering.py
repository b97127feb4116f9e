"""The import direction of the architecture holds."""

import re
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _modules(package: str) -> list[str]:
    return [
        "loopgraph." + ".".join(p.relative_to(REPO).with_suffix("").parts).removesuffix(".__init__")
        for p in sorted((REPO / package).rglob("*.py"))
    ]



def test_frontend_and_backend_do_not_import_rerun_or_matplotlib():
    modules = _modules("frontend") + _modules("backend")
    code = (
        "import importlib, sys\n"
        f"for m in {modules!r}: importlib.import_module(m)\n"
        "bad = sorted(m for m in sys.modules if m.split('.')[0] in ('rerun', 'matplotlib')\n"
        "             or m.startswith('loopgraph.eval'))\n"
        "print(','.join(bad))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "", f"frontend/backend pulled in: {out.stdout.strip()}"


def test_frontend_does_not_import_backend_or_gtsam():
    code = (
        "import importlib, sys\n"
        f"for m in {_modules('frontend')!r}: importlib.import_module(m)\n"
        "print(','.join(sorted(m for m in sys.modules\n"
        "                       if m.split('.')[0] == 'gtsam' or m.startswith('loopgraph.backend'))))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""


def test_gtsam_and_rerun_each_have_one_importer():
    pattern = re.compile(r"^\s*(import|from)\s+(gtsam|rerun)\b", re.MULTILINE)
    importers: dict[str, set[str]] = {"gtsam": set(), "rerun": set()}
    for package in ("frontend", "backend", "eval"):
        for path in (REPO / package).rglob("*.py"):
            for match in pattern.finditer(path.read_text()):
                importers[match.group(2)].add(path.relative_to(REPO).as_posix())
    # gtsam only inside the backend/gtsam_adapter/ package
    assert all(path.startswith("backend/gtsam_adapter/") for path in importers["gtsam"]), importers["gtsam"]
    assert {path.rsplit("/", 1)[0] for path in importers["rerun"]} <= {"eval/recording"}


def test_code_imports_only_the_installed_package():
    """``from frontend...`` would work from the checkout but not once installed."""
    # also inside strings: code run in a subprocess from the checkout would import a second copy
    pattern = re.compile(r"^\s*[\"']?(?:import|from)\s+(frontend|backend|eval)\b", re.MULTILINE)
    offenders = [
        path.relative_to(REPO).as_posix()
        for folder in ("frontend", "backend", "eval", "loopgraph", "scripts", "tests")
        for path in (REPO / folder).rglob("*.py")
        if pattern.search(path.read_text())
    ]
    assert offenders == []
