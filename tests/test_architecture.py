"""The shape of the code: no module of afford imports another in a cycle (counting
every import: top-level, function-level and the lazy names of a PEP 562 package,
``_HOME``), and the names the CLI needs load without MuJoCo or torch."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import afford

ROOT = Path(afford.__file__).resolve().parent


def module_names() -> dict[str, Path]:
    out = {}
    for path in ROOT.rglob("*.py"):
        parts = ("afford", *path.relative_to(ROOT).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def _lazy_homes(tree: ast.Module, package: str) -> set[str]:
    """Submodules named as values of a module-level ``_HOME`` dict (lazy package)."""
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(getattr(t, "id", None) == "_HOME" for t in node.targets) \
                and isinstance(node.value, ast.Dict):
            return {f"{package}.{v.value}" for v in node.value.values if isinstance(v, ast.Constant)}
    return set()


def import_graph() -> dict[str, set[str]]:
    modules = module_names()
    graph = {}
    for name, path in modules.items():
        tree = ast.parse(path.read_text(), str(path))
        is_package = path.name == "__init__.py"
        package = name if is_package else name.rpartition(".")[0]
        targets = set()
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                targets.update(a.name for a in node.names)
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    up = package.split(".")[: len(package.split(".")) - node.level + 1]
                    base = ".".join([*up, base] if base else up)
                # ``from pkg import sub`` needs the submodule ``pkg.sub`` (its package
                # loads with it anyway); ``from mod import name`` needs ``mod``
                for a in node.names:
                    sub = f"{base}.{a.name}"
                    targets.add(sub if sub in modules else base)
        if is_package:
            targets |= _lazy_homes(tree, name)
        graph[name] = {t for t in targets if t in modules and t != name}
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The graph's strongly connected components with more than one module
    (Tarjan's algorithm): every set of modules that import each other in a cycle."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found = []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                found.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return sorted(found)


# The bench engine and its experiments import each other (issue 16, problem 4: typed
# bench hooks, done in parallel); delete this allowance when that lands.
KNOWN_CYCLES: list[list[str]] = []  # none left


def test_the_graph_sees_function_level_and_lazy_imports():
    g = import_graph()
    assert "afford.sim.episode" in g["afford.sim"]  # lazy: TeaWorld
    assert "afford.sim.world" in g["afford.sim.episode"]  # top level
    assert "afford.sim" in g["afford.cli.sim"] or "afford.sim.rollout" in g["afford.cli.sim"]  # in _demo()
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


def test_no_module_imports_another_in_a_cycle():
    found = [c for c in cycles(import_graph()) if c not in KNOWN_CYCLES]
    assert not found, "modules that import each other: " + "; ".join(" <-> ".join(c) for c in found)


def _loaded_after(code: str) -> set[str]:
    out = subprocess.run([sys.executable, "-c", code + "\nimport sys\nprint(' '.join(sys.modules))"],
                         capture_output=True, text=True, check=True)
    return set(out.stdout.split())


def test_the_simulators_names_layouts_and_rollout_load_without_mujoco():
    loaded = _loaded_after("from afford.sim.catalog import LAYOUTS, CONTROL_DT\n"
                           "from afford.sim.subtasks import SUBTASKS\n"
                           "import afford.sim.layouts, afford.sim.rollout, afford.sim.demos\n"
                           "from afford.sim import TASK_ORDER")
    assert "afford.sim.rollout" in loaded
    assert "mujoco" not in loaded and "torch" not in loaded


def test_building_the_cli_loads_neither_mujoco_nor_torch():
    loaded = _loaded_after("from afford.cli.main import build_parser\nbuild_parser()")
    assert "afford.sim.catalog" in loaded and "afford.compose.spec" in loaded  # the real names
    assert not {"mujoco", "torch", "afford.sim.world", "afford.compose.runner"} & loaded


def test_the_physics_knows_nothing_of_tasks_episodes_or_demonstrators():
    g = import_graph()

    def reach(start):
        seen, todo = set(), [start]
        while todo:
            for m in g[todo.pop()] - seen:
                seen.add(m)
                todo.append(m)
        return seen

    assert not {"afford.sim.predicates", "afford.sim.subtasks", "afford.sim.episode", "afford.sim.demos",
                "afford.sim.rollout"} & reach("afford.sim.world")
    assert "afford.sim.episode" not in reach("afford.sim.predicates")
    assert not {"afford.sim.episode", "afford.sim.world", "afford.sim.rollout"} & reach("afford.sim.subtasks")


def _package(module: str) -> str:
    """The top package of an afford module (``afford.sim.world`` -> ``sim``), or the
    module itself for a ground-floor module (``afford.panda`` -> ``panda``)."""
    return module.split(".")[1] if module.count(".") else module


def test_no_module_uses_another_packages_private_names():
    """A ``_name`` is its own package's business: one package reaching into another's
    (``panda._rx``, as the real robot's joint-limit check once did into the simulator)
    ties the two together where neither says so."""
    found = []
    for name, path in module_names().items():
        tree = ast.parse(path.read_text(), str(path))
        aliases = {}
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("afford"):
                for a in node.names:
                    aliases[a.asname or a.name] = f"{node.module}.{a.name}"
                    if a.name.startswith("_") and not a.name.startswith("__") \
                            and _package(node.module) != _package(name):
                        found.append(f"{name} imports {node.module}.{a.name}")
            elif isinstance(node, ast.Import):
                aliases.update({a.asname or a.name: a.name for a in node.names if a.name.startswith("afford")})
        for node in ast.walk(tree):
            if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) \
                    and node.value.id in aliases and node.attr.startswith("_") and not node.attr.startswith("__") \
                    and _package(aliases[node.value.id]) != _package(name):
                found.append(f"{name} uses {aliases[node.value.id]}.{node.attr}")
    assert not found, "; ".join(found)


def test_the_panda_is_numbers_on_the_ground_floor():
    """afford.panda imports nothing of afford, so the simulator and the real-robot
    adapters both build on it."""
    g = import_graph()
    assert g["afford.panda"] == set()
    assert "afford.panda" in g["afford.sim.world"] and "afford.panda" in g["afford.robots.panda_limits"]
    loaded = _loaded_after("import afford.panda")
    assert not {m for m in loaded if m.startswith("afford.")} - {"afford.panda"}
    assert "mujoco" not in loaded and "torch" not in loaded


def test_the_shared_file_helpers_are_on_the_ground_floor():
    """afford.files (the one TOML reader, the one figure writer) imports nothing of afford,
    so every package may use it; the MJCF number formatter is the simulator's own."""
    g = import_graph()
    assert g["afford.files"] == set()
    assert {"afford.compose.spec", "afford.perception.config", "afford.compose.report", "afford.data.summary",
            "afford.sim.layout_figure"} <= {m for m, deps in g.items() if "afford.files" in deps}
    assert {"afford.sim.scene", "afford.sim.objects", "afford.sim.panda"} <= {
        m for m, deps in g.items() if "afford.sim.mjcf" in deps}


def test_the_bench_engine_imports_no_experiment_and_no_bench_module_the_cli():
    """afford.bench.engine (cells, cache, provenance, results files) is below the
    experiments that use it: none of its modules imports an experiment, and nothing in
    afford.bench imports the command line."""
    g = import_graph()
    engine = {m for m in g if m.startswith("afford.bench.engine")}
    assert {"afford.bench.engine.cells", "afford.bench.engine.pipeline", "afford.bench.engine.provenance"} <= engine
    for m in engine:
        above = {d for d in g[m] if d.startswith("afford.bench.") and d not in engine}
        assert not above, f"{m} imports {sorted(above)}"
    for m in (m for m in g if m.startswith("afford.bench")):
        assert not {d for d in g[m] if d.startswith("afford.cli")}, m
    # the experiments are functions over typed configs: none of them parses a command line
    for name, path in module_names().items():
        if name.startswith("afford.bench"):
            tree = ast.parse(path.read_text())
            imported = {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
            imported |= {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module}
            assert "argparse" not in imported, f"{name} imports argparse"


def test_every_code_input_of_the_provenance_stamps_exists():
    """A path in CODE_INPUTS that no longer exists (a module moved) would hash as nothing,
    and the stamps would stop seeing changes to it."""
    from afford.bench.engine.provenance import CODE_INPUTS

    for scope, paths in CODE_INPUTS.items():
        for rel in paths:
            assert (ROOT / rel).exists(), f"{scope}: {rel} is not under {ROOT}"


def test_the_data_recipe_knows_no_subtask():
    """The data recipe names no sub-task: their departures from its defaults live in their
    modules (``SubTask.data``, afford.sim.subtasks), and the callers above both (afford
    train, the benches) put them beneath what is set. (data.record runs the simulator's one
    rollout loop, ``afford.sim.rollout``, so data as a whole does reach sim.)"""
    g = import_graph()
    seen, todo = set(), ["afford.data.recipe"]
    while todo:
        for m in g[todo.pop()] - seen:
            seen.add(m)
            todo.append(m)
    assert not {m for m in seen if m.startswith("afford.sim")}
    import afford.data.recipe as recipe

    assert not hasattr(recipe, "SUBTASK_DATA") and not hasattr(recipe, "subtask_data")


def test_the_subtask_registry_loads_without_mujoco_or_torch():
    loaded = _loaded_after("from afford.sim.subtasks import SUBTASKS\n"
                           "assert all(s.success and s.plan for s in SUBTASKS.values())")
    assert "afford.sim.subtasks.t1_rotate_grasp_cup" in loaded
    assert not {"mujoco", "torch", "afford.sim.world", "afford.sim.episode"} & loaded
