"""The bench's modules import one another without a cycle, function-level imports included,
and the evaluation loop that ``afford run`` uses knows nothing of the bench or the CLI."""

import ast
from pathlib import Path

import afford

SRC = Path(afford.__file__).parent


def _imports(path: Path) -> set[str]:
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            out.add(node.module)
            out |= {f"{node.module}.{a.name}" for a in node.names}  # "from afford.bench import hooks"
    return out


def _find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    path: list[str] = []

    def visit(n):
        state[n] = 1
        path.append(n)
        for m in sorted(graph.get(n, ())):
            if state.get(m) == 1:
                return path[path.index(m):] + [m]
            if m not in state and (found := visit(m)):
                return found
        state[n] = 2
        path.pop()
        return None

    for n in sorted(graph):
        if n not in state and (found := visit(n)):
            return found
    return None


def test_no_import_cycle_within_the_bench():
    modules = {f"afford.bench.{p.stem}": p for p in (SRC / "bench").glob("*.py") if p.stem != "__init__"}
    graph = {name: {m for m in _imports(path) if m in modules and m != name} for name, path in modules.items()}
    assert graph["afford.bench.experiments"] >= {"afford.bench.hooks"}  # the graph is really read
    assert _find_cycle(graph) is None, f"import cycle: {' -> '.join(_find_cycle(graph))}"
    assert not graph["afford.bench.hooks"]  # the typed settings depend on no bench module


def test_the_cycle_finder_finds_cycles():
    assert _find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _find_cycle({"a": {"b"}, "b": set(), "c": {"a", "b"}}) is None


def test_the_evaluation_loop_lives_below_bench_and_cli():
    used = _imports(SRC / "evaluation.py")
    assert not {m for m in used if m.startswith(("afford.bench", "afford.cli"))}
    assert "afford.evaluation.evaluate" in _imports(SRC / "cli" / "run.py")
    assert not {m for m in _imports(SRC / "cli" / "run.py") if m.startswith("afford.bench.pipeline")}
