"""The package's layers: imports point one way, private names stay private, modules stay small.

Read from the source with ``ast`` (every ``import`` statement, at module level or inside a function),
so a cycle hidden in a function-level import counts as one.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "sb3_pcdqn"
MAX_LINES = 400
#: modules over MAX_LINES that are one concern best read whole; each says why in its docstring
WHOLE = {"sb3_pcdqn.envs.core"}


def _modules() -> dict[str, Path]:
    modules = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        modules[".".join(parts)] = path
    return modules


MODULES = _modules()


def _imports(name: str, path: Path, everything: bool = False) -> list[tuple[str, list[str], int]]:
    """(imported module, names taken from it, line) for every import of the package (or, with
    ``everything``, of anything) in ``path``."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            found += [(alias.name, [], node.lineno) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:  # relative: from .x import y
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*anchor, base] if base else anchor)
            found.append((base, [alias.name for alias in node.names], node.lineno))
    return [(module, names, line) for module, names, line in found
            if everything or module.split(".")[0] == "sb3_pcdqn"]


def _graph() -> dict[str, set[str]]:
    """Module -> the package's modules it imports (``from pkg import submodule`` counts the submodule)."""
    graph: dict[str, set[str]] = {name: set() for name in MODULES}
    for name, path in MODULES.items():
        for module, names, _ in _imports(name, path):
            targets = [f"{module}.{n}" for n in names if f"{module}.{n}" in MODULES] or [module]
            graph[name].update(t for t in targets if t in MODULES and t != name)
    return graph


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import cycle of ``graph`` (its modules, first repeated last), or None."""
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    path: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        path.append(node)
        for succ in sorted(graph[node]):
            if state.get(succ) == 1:
                return [*path[path.index(succ):], succ]
            if succ not in state and (found := visit(succ)):
                return found
        path.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state and (found := visit(node)):
            return found
    return None


def _is_package_init(module: str) -> bool:
    return MODULES[module].name == "__init__.py"


def test_the_graph_sees_the_package():
    graph = _graph()
    assert {"sb3_pcdqn.cli", "sb3_pcdqn.envs.core", "sb3_pcdqn.experiments.running.grid"} <= set(graph)
    assert "sb3_pcdqn.envs.core" in graph["sb3_pcdqn.envs.sim"]


def test_no_import_cycle():
    """A package ``__init__`` re-exporting its modules is not a layer of its own: edges into an
    ``__init__`` from its own submodules would be cycles, so they are left out only for a module
    importing its own package's ``__init__`` (``from sb3_pcdqn.envs import _x`` inside ``envs``)."""
    graph = _graph()
    for name, targets in graph.items():
        graph[name] = {t for t in targets if not (_is_package_init(t) and name.startswith(f"{t}."))}
    assert _cycle(graph) is None, " -> ".join(_cycle(graph) or [])


def test_cycle_finder_finds_one():
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b"}, "b": set()}) is None


def test_no_module_imports_another_modules_private_names():
    """A private submodule (``envs/_rng.py``) is its package's: its siblings may import it, no one else."""
    offences = []
    for name, path in MODULES.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        for module, names, line in _imports(name, path):
            private = [n for n in names if n.startswith("_") and not n.endswith("__")
                       and not (f"{module}.{n}" in MODULES and module == package)]
            parts = module.split(".")
            private += [p for i, p in enumerate(parts) if p.startswith("_") and ".".join(parts[:i]) != package]
            if private:
                offences.append(f"{path.relative_to(PACKAGE.parent)}:{line}: {module} {', '.join(private)}")
    assert not offences, "\n".join(offences)


@pytest.mark.parametrize("name", sorted(MODULES))
def test_modules_are_small_or_say_why(name):
    path = MODULES[name]
    lines = len(path.read_text(encoding="utf-8").splitlines())
    if name in WHOLE:
        doc = ast.get_docstring(ast.parse(path.read_text(encoding="utf-8"))) or ""
        assert "read whole" in doc or "reads best whole" in doc, f"{name}: {lines} lines; its docstring must say why"
    else:
        assert lines <= MAX_LINES, f"{name}: {lines} lines (at most {MAX_LINES}, or one concern that says why)"


def test_the_algorithm_package_does_not_import_baselines_or_experiments():
    for name, path in MODULES.items():
        if name.startswith(("sb3_pcdqn.dqn", "sb3_pcdqn.envs")):
            for module, _, line in _imports(name, path, everything=True):
                assert not module.startswith(("sb3_contrib", "sb3_pcdqn.experiments", "sb3_pcdqn.baselines",
                                              "sb3_pcdqn.cli")), f"{name}:{line} imports {module}"


# --------------------------------------------------------------------- experiments/ by concern
#: the subpackages of ``experiments/``, lowest first: each imports only those before it
EXPERIMENT_LAYERS = ("schema", "folders", "evaluation", "reports", "running", "tuning")
EXPERIMENTS = PACKAGE / "experiments"


def _subpackage(module: str) -> str | None:
    parts = module.split(".")
    return parts[2] if len(parts) > 3 and parts[:2] == ["sb3_pcdqn", "experiments"] else None


def test_experiments_is_grouped_by_concern_into_documented_subpackages():
    assert not [p.name for p in EXPERIMENTS.glob("*.py") if p.name != "__init__.py"], "a module outside a subpackage"
    found = {p.name for p in EXPERIMENTS.iterdir() if (p / "__init__.py").is_file()}
    assert found == set(EXPERIMENT_LAYERS)
    for layer in EXPERIMENT_LAYERS:
        init = EXPERIMENTS / layer / "__init__.py"
        doc = ast.get_docstring(ast.parse(init.read_text(encoding="utf-8")))
        assert doc and len(doc.splitlines()) == 1, f"{layer}: a one-line docstring of what it holds"
        assert len(init.read_text(encoding="utf-8").splitlines()) == 1, f"{layer}/__init__.py imports nothing"


def _upward(modules: dict[str, Path]) -> list[str]:
    """Imports (at module level or in a function) from a subpackage of ``experiments/`` into a higher one
    of :data:`EXPERIMENT_LAYERS`, as ``file:line: importer -> imported``."""
    upward = []
    for name, path in modules.items():
        own = _subpackage(name)
        for module, names, line in _imports(name, path) if own else []:
            for target in [f"{module}.{n}" for n in names if f"{module}.{n}" in modules] or [module]:
                other = _subpackage(target) or _subpackage(f"{target}.x")
                if other in EXPERIMENT_LAYERS and EXPERIMENT_LAYERS.index(other) > EXPERIMENT_LAYERS.index(own):
                    upward.append(f"{path.name}:{line}: {name} -> {target}")
    return upward


def test_experiments_subpackages_import_only_those_below():
    assert not _upward(MODULES), "\n".join(_upward(MODULES))


def test_the_subpackage_check_sees_an_upward_import(tmp_path):
    (tmp_path / "a.py").write_text("def f():\n    from sb3_pcdqn.experiments.tuning import tune\n", encoding="utf-8")
    (tmp_path / "b.py").write_text("from sb3_pcdqn.experiments.schema.config import RunConfig\n", encoding="utf-8")
    fake = {"sb3_pcdqn.experiments.folders.a": tmp_path / "a.py", "sb3_pcdqn.experiments.running.b": tmp_path / "b.py",
            "sb3_pcdqn.experiments.tuning.tune": tmp_path / "a.py"}
    assert _upward(fake) == ["a.py:2: sb3_pcdqn.experiments.folders.a -> sb3_pcdqn.experiments.tuning.tune"]


# --------------------------------------------------------------------- other objects' private attributes
REPO = PACKAGE.parent
#: every read or write of another object's underscore attribute (``obj._x``, ``obj`` not ``self``, ``cls`` or
#: ``super()``) outside ``sb3_pcdqn/dqn``, by file and expression, with the reason it is there
PRIVATE_ATTRIBUTES_ALLOWED = {
    ("sb3_pcdqn/experiments/running/storage.py", "study._storage"):
        "Optuna (checked with 4.x) has no public way to fail and requeue another process's RUNNING trial; "
        "its storage's heartbeat callback does it",
    ("sb3_pcdqn/experiments/running/storage.py", "trial._trial_id"):
        "the storage calls of that requeue take Optuna's internal trial id, which FrozenTrial keeps private",
    ("benchmarks/train.py", "model._n_updates"):
        "SB3's DQN counts its gradient steps only in the private _n_updates (the benchmark reports them)",
    ("sb3_pcdqn/lifeline.py", "os._exit"):
        "os._exit is the standard library's documented way for a child to exit at once (no atexit handlers, no "
        "flushing of buffers inherited from the parent); the underscore is the standard library's, not private",
}


def _private_attributes(base: Path, root: Path = REPO) -> list[tuple[str, int, str]]:
    """(file relative to ``root``, line, expression) of every ``obj._x`` under ``base`` where ``obj`` is not
    ``self``, ``cls`` or ``super()``."""
    found = []
    for path in sorted(base.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if not (isinstance(node, ast.Attribute) and node.attr.startswith("_")):
                continue
            if node.attr.startswith("__") and node.attr.endswith("__"):
                continue
            owner = node.value
            if isinstance(owner, ast.Name) and owner.id in ("self", "cls"):
                continue
            if isinstance(owner, ast.Call) and isinstance(owner.func, ast.Name) and owner.func.id == "super":
                continue
            found.append((path.relative_to(root).as_posix(), node.lineno, ast.unparse(node)))
    return found


def test_the_private_attribute_finder_finds_them(tmp_path):
    (tmp_path / "m.py").write_text("class A:\n    def f(self, o):\n        self._a = o._b\n        super()._c()\n"
                                   "        return cls._d, o.__dict__, th._fused_adam_\n", encoding="utf-8")
    assert [e for _, _, e in _private_attributes(tmp_path, tmp_path)] == ["o._b", "th._fused_adam_"]


def test_the_learner_reads_no_other_object_s_private_attributes():
    found = [f"{file}:{line}: {expr}" for file, line, expr in _private_attributes(PACKAGE / "dqn")]
    assert not found, "\n".join(found)


def test_every_other_private_attribute_read_is_listed_with_its_reason():
    found = _private_attributes(PACKAGE) + _private_attributes(REPO / "benchmarks")
    unlisted = [f"{file}:{line}: {expr}" for file, line, expr in found
                if not file.startswith("sb3_pcdqn/dqn/") and (file, expr) not in PRIVATE_ATTRIBUTES_ALLOWED]
    assert not unlisted, "\n".join(unlisted)
    stale = set(PRIVATE_ATTRIBUTES_ALLOWED) - {(file, expr) for file, _, expr in found}
    assert not stale, f"listed but no longer there: {sorted(stale)}"
