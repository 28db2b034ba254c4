"""What a fresh install needs: every module imports, every import is declared, the wheel carries its data."""

from __future__ import annotations

import ast
import importlib
import importlib.metadata as metadata
import pkgutil
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
import tomllib

import sb3_pcdqn

ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())


def _modules(package: str) -> list[str]:
    module = importlib.import_module(package)
    return [package, *(info.name for info in pkgutil.walk_packages(module.__path__, prefix=f"{package}."))]


def test_every_module_of_the_package_and_the_benchmarks_imports() -> None:
    names = _modules("sb3_pcdqn") + _modules("benchmarks")
    assert {"sb3_pcdqn.__main__", "sb3_pcdqn.grids", "benchmarks.__main__",
            "sb3_pcdqn.experiments.tuning.tune"} <= set(names)
    for name in names:
        importlib.import_module(name)  # a missing dependency is a ModuleNotFoundError naming it


def _norm(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def _declared(specs: list[str]) -> set[str]:
    return {_norm(re.split(r"[\s\[<>=!~;]", spec, maxsplit=1)[0]) for spec in specs}


def _optional(tree: ast.AST) -> set[int]:
    """Ids of the nodes inside ``try:`` blocks that catch ImportError (optional imports)."""
    guarded: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Try) and any(
                isinstance(h.type, ast.Name) and h.type.id in ("ImportError", "ModuleNotFoundError")
                for h in node.handlers):
            guarded |= {id(inner) for statement in node.body for inner in ast.walk(statement)}
    return guarded


def _third_party_imports(folder: Path) -> dict[str, str]:
    """Top-level names imported by the files under ``folder`` that are neither stdlib nor local (and not
    optional, inside ``try: ... except ImportError``) -> where."""
    found: dict[str, str] = {}
    local = {"sb3_pcdqn", "benchmarks", "tests", *(p.stem for p in (ROOT / "tests").glob("*.py"))}
    for path in sorted(folder.rglob("*.py")):
        tree = ast.parse(path.read_text())
        optional = _optional(tree)
        for node in ast.walk(tree):
            if id(node) in optional:
                continue
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
                names = [node.module]
            else:
                continue
            for name in names:
                top = name.split(".")[0]
                if top not in sys.stdlib_module_names and top not in local:
                    found.setdefault(top, f"{path.relative_to(ROOT)}:{node.lineno}")
    return found


@pytest.mark.parametrize(("folder", "extras"), [("sb3_pcdqn", ()), ("benchmarks", ("test",)), ("tests", ("test",))])
def test_every_import_is_declared(folder: str, extras: tuple[str, ...]) -> None:
    """The package's imports are dependencies; the benchmarks' and tests' are dependencies or the test
    extra (which the README's test line installs), each distribution named directly, not only reached
    through another one."""
    project = PYPROJECT["project"]
    declared = _declared(project["dependencies"])
    for extra in extras:
        declared |= _declared(project["optional-dependencies"][extra])
    owners = metadata.packages_distributions()
    missing = []
    for top, where in _third_party_imports(ROOT / folder).items():
        distributions = {_norm(d) for d in owners.get(top, [top])}
        if not distributions & declared:
            missing.append(f"{where}: {top} ({', '.join(sorted(distributions))})")
    assert not missing, f"imports that {folder}'s install does not declare: {missing}"


def test_the_bench_extra_is_part_of_the_test_extra() -> None:
    extras = PYPROJECT["project"]["optional-dependencies"]
    assert _declared(extras["bench"]) <= _declared(extras["test"])


def test_public_names_are_all_in_all() -> None:
    for name in sb3_pcdqn.__all__:  # names are imported on first use: use them all first
        getattr(sb3_pcdqn, name)
    public = {name for name in dir(sb3_pcdqn) if not name.startswith("_")
              and (type(getattr(sb3_pcdqn, name)).__name__ != "module" or name == "minefield_v0")}
    assert public | {"__version__"} == set(sb3_pcdqn.__all__)
    for name in ("run_trials", "outcome_rates", "DivergenceError", "PCDQN", "make_minefield_vec_env"):
        assert name in sb3_pcdqn.__all__
    for name in sb3_pcdqn.__all__:
        assert getattr(sb3_pcdqn, name) is not None


def test_python_dash_m_runs_the_command_line() -> None:
    proc = subprocess.run([sys.executable, "-m", "sb3_pcdqn", "--version"], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == f"sb3-pcdqn {sb3_pcdqn.__version__}"


def test_wheel_carries_the_grids_and_py_typed(tmp_path: Path) -> None:
    """A non-editable install gets the shipped grids (package data) and the typing marker."""
    proc = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(tmp_path), str(ROOT)],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    (wheel,) = tmp_path.glob("sb3_pcdqn-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    shipped = {f"sb3_pcdqn/grids/{p.name}" for p in (ROOT / "sb3_pcdqn" / "grids").glob("*.yaml")}
    assert {"sb3_pcdqn/grids/smoke.yaml", "sb3_pcdqn/grids/paper.yaml"} <= shipped <= names
    assert "sb3_pcdqn/py.typed" in names and "sb3_pcdqn/__main__.py" in names
    assert not any(name.startswith(("tests/", "benchmarks/", "reports/")) for name in names)


def test_report_and_compare_load_neither_torch_nor_stable_baselines3(tmp_path: Path) -> None:
    """The verbs that read a grid folder import no ML library (the run folder's format lives apart from the
    trainer, and the package's public names are imported on first use)."""
    folder = tmp_path / "paper"
    folder.mkdir()
    shutil.copy(ROOT / "reports" / "paper" / "intervals.csv", folder / "intervals.csv")
    code = ("import sys; from sb3_pcdqn.cli import main; "
            "codes = [main(['report', 'paper']), main(['compare', 'paper:pcdqn', 'paper:d3qn_per'])]; "
            "heavy = ('torch', 'stable_baselines3', 'pettingzoo', 'optuna'); "
            "print(codes, sorted(m for m in heavy if m in sys.modules))")
    proc = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.splitlines()[-1] == "[0, 0] []", proc.stdout
    assert (folder / "summary.csv").is_file() and (folder / "fig8_outcomes.png").is_file()
