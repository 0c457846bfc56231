"""The layers hold in the imports.

Walks every module of the wheel (``mjnav/``, plus ``tasks/``, ``agents/`` and
``eval/``, installed as ``mjnav.tasks``, ``mjnav.agents``, ``mjnav.eval``) and
checks that each import of an mjnav module points at the same layer or one
below it, and that mjnav modules are imported at module level except where a
module says why not (the allow-list below).
"""

from __future__ import annotations

import ast
import pathlib

import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent
SOURCES = {"mjnav": ROOT / "mjnav", "mjnav.tasks": ROOT / "tasks", "mjnav.agents": ROOT / "agents",
           "mjnav.eval": ROOT / "eval"}

# Lowest first. A module may import its own layer and the layers below it.
LAYERS = (
    ("foundation", ("mjnav.errors", "mjnav.io", "mjnav.seeds", "mjnav.resources", "mjnav.assets", "mjnav.supervisor",
                    "mjnav.provenance")),
    ("simulation", ("mjnav.sim",)),
    ("task", ("mjnav.tasks",)),
    # The package root re-exports the front-ends' make_env, so importing it counts as a front-end import.
    ("front-ends", ("mjnav.envs", "mjnav")),
    ("agents", ("mjnav.agents",)),
    ("eval", ("mjnav.eval",)),
    ("training", ("mjnav.training",)),
    ("tools and CLI", ("mjnav.tools", "mjnav.commands", "mjnav.cli")),
)

# (module, imported module prefix): in-function imports of mjnav code, each with its reason in the module.
LOCAL_IMPORTS_ALLOWED = {
    # A command's parser is light and its run imports the work: --help must not load the
    # simulator, torch or plotting (and MUJOCO_GL must be set before mujoco loads).
    ("mjnav.commands.bench", "mjnav.commands.bench_impl"),
    ("mjnav.commands.train", "mjnav.commands.train_impl"),
    ("mjnav.commands.render", "mjnav.commands.render_impl"),
    ("mjnav.commands.perf", "mjnav.commands.perf_impl"),
    ("mjnav.commands.episodes", "mjnav.commands.episodes_impl"),
    # `mjnav train --help` builds its flags from DQNConfig: checking a config needs torch and
    # the simulator, the dataclass must not (--help must not load the simulator or torch).
    ("mjnav.training.dqn.config", "mjnav.agents.dqn"),
    ("mjnav.training.dqn.config", "mjnav.tasks"),
    ("mjnav.training.dqn.config", "mjnav.training.dqn.shaping"),
    ("mjnav.commands.report", "mjnav.commands.report_impl"),  # the parser loads no numpy or scipy
    ("mjnav.commands.report_impl", "mjnav.eval.report_plot"),  # the bench and torch only for --plot
}


def layer_of(module: str) -> int:
    """Index in LAYERS of the longest matching prefix."""
    best, best_len = None, -1
    for rank, (_name, prefixes) in enumerate(LAYERS):
        for prefix in prefixes:
            if (module == prefix or module.startswith(prefix + ".")) and len(prefix) > best_len:
                best, best_len = rank, len(prefix)
    if best is None:
        raise AssertionError(f"{module} belongs to no layer; add it to LAYERS")
    return best


def modules():
    """(module name, path) of every Python module of the wheel."""
    for package, folder in SOURCES.items():
        for path in sorted(folder.rglob("*.py")):
            rel = path.relative_to(folder).with_suffix("")
            parts = [p for p in rel.parts if p != "__init__"]
            if package == "mjnav" and parts and parts[0] in ("tasks", "agents", "eval"):
                continue
            yield ".".join([package, *parts]), path


def imports(path: pathlib.Path, module: str):
    """(imported module, line, at module level?) for every mjnav import in ``path``."""
    tree = ast.parse(path.read_text())
    is_package = path.name == "__init__.py"
    local_lines = {n.lineno for f in ast.walk(tree) if isinstance(f, (ast.FunctionDef, ast.AsyncFunctionDef))
                   for n in ast.walk(f) if isinstance(n, (ast.Import, ast.ImportFrom))}
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = module.split(".")
                base = base if is_package else base[:-1]
                base = base[:len(base) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module
            names = [target]
            if node.module is None or target == "mjnav" or target.endswith(".agents"):
                # `from mjnav.agents import astar` imports the submodule.
                names = [f"{target}.{a.name}" for a in node.names]
        else:
            continue
        for name in names:
            if name == "mjnav" or name.startswith("mjnav."):
                yield _resolve(name), node.lineno, node.lineno not in local_lines


def _resolve(name: str) -> str:
    # `from mjnav import __version__` / `from mjnav.agents import dqn`: keep real module paths only.
    parts = name.split(".")
    if parts[-1].startswith("__"):
        parts = parts[:-1]
    return ".".join(parts)


ALL = list(modules())


def test_every_module_has_a_layer():
    for module, _path in ALL:
        layer_of(module)


@pytest.mark.parametrize("module,path", ALL, ids=[m for m, _ in ALL])
def test_imports_point_down(module, path):
    mine = layer_of(module)
    for target, line, _top in imports(path, module):
        theirs = layer_of(target)
        assert theirs <= mine, (f"{path.relative_to(ROOT)}:{line}: {module} ({LAYERS[mine][0]}) imports "
                                f"{target} ({LAYERS[theirs][0]}), a layer above it")


@pytest.mark.parametrize("module,path", ALL, ids=[m for m, _ in ALL])
def test_mjnav_imports_are_at_module_level(module, path):
    for target, line, top in imports(path, module):
        if top:
            continue
        assert any(module == m and (target == p or target.startswith(p + "."))
                   for m, p in LOCAL_IMPORTS_ALLOWED), \
            f"{path.relative_to(ROOT)}:{line}: {module} imports {target} inside a function"


def test_agents_import_neither_eval_nor_training():
    for module, path in ALL:
        if module.startswith("mjnav.agents"):
            for target, line, _ in imports(path, module):
                assert not target.startswith(("mjnav.eval", "mjnav.training")), f"{module}:{line} -> {target}"


def test_metrics_are_pure():
    """eval/metrics.py and what it imports of mjnav load no torch."""
    source = (ROOT / "eval" / "metrics.py").read_text() + (ROOT / "eval" / "records.py").read_text()
    tree = ast.parse(source)
    for node in ast.walk(tree):
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else [node.module or ""]
            assert not any(n.split(".")[0] in ("torch", "tensordict", "torchrl") for n in names)


def test_largest_module_is_well_under_400_lines():
    sizes = {str(p.relative_to(ROOT)): len(p.read_text().splitlines()) for _m, p in ALL}
    largest = max(sizes, key=sizes.get)
    assert sizes[largest] < 400, f"{largest} has {sizes[largest]} lines"
