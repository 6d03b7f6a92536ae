"""holo's layers: the import graph has no cycle, deferred imports inside functions included, and none
either once the ``if TYPE_CHECKING:`` blocks (which never run, but which readers and diagram tools
follow) are counted too."""

import ast
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src"


def _module_name(path: Path) -> str:
    parts = path.relative_to(SRC).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _runtime_imports(tree: ast.AST, type_checking: bool = False) -> set[str]:
    """Every import that runs (module level and inside functions); ``if TYPE_CHECKING:`` blocks only
    with ``type_checking``."""
    out: set[str] = set()
    for node in ast.iter_child_nodes(tree):
        if not type_checking and isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            continue
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out |= {node.module} | {f"{node.module}.{a.name}" for a in node.names}
        out |= _runtime_imports(node, type_checking)
    return out


def import_graph(type_checking: bool = False) -> dict[str, set[str]]:
    files = {_module_name(p): p for p in (SRC / "holo").rglob("*.py")}
    graph = {}
    for name, path in files.items():
        imports = _runtime_imports(ast.parse(path.read_text()), type_checking)
        deps = {d for d in imports if d in files and d != name}
        # Importing holo.a.b runs holo/a/__init__.py first.
        deps |= {".".join(d.split(".")[:k]) for d in set(deps) for k in range(2, d.count(".") + 1)}
        graph[name] = {d for d in deps if d in files and d != name and not name.startswith(d + ".")}
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(n: str) -> list[str] | None:
        state[n] = 1
        stack.append(n)
        for m in sorted(graph[n]):
            if state.get(m) == 1:
                return [*stack[stack.index(m) :], m]
            if m not in state and (found := visit(m)):
                return found
        stack.pop()
        state[n] = 2
        return None

    for n in sorted(graph):
        if n not in state and (found := visit(n)):
            return found
    return None


def test_the_import_graph_has_no_cycle():
    assert find_cycle(import_graph()) is None, " -> ".join(find_cycle(import_graph()))


def test_no_cycle_either_through_type_checking_imports():
    graph = import_graph(type_checking=True)
    assert find_cycle(graph) is None, " -> ".join(find_cycle(graph))


def test_the_cycle_finder_finds_one():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]


def test_parsing_the_command_line_loads_no_heavy_library():
    """``holo --help`` and every sub-command's help answer at once: torch, Lightning, OpenCV, shapely
    and the OSM readers load when a command runs, not to parse its arguments."""
    import subprocess
    import sys

    code = (
        "import sys\n"
        "from holo.cli.main import build_parser\n"
        "build_parser()\n"
        "heavy = ('torch', 'lightning', 'cv2', 'shapely', 'osmium', 'matplotlib', 'holo.osm.reader')\n"
        "print(sorted(m for m in heavy if m in sys.modules))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]", out.stdout
