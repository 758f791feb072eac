"""``import easypoly`` stays light: no devkit, numba, Ray, torch, pandas or matplotlib; the
tracker, the pipeline, the command line and even ``easypoly.viz`` load no matplotlib until a
picture is drawn; only the detection toolkit (``easypoly.detect``) loads torch."""

import subprocess
import sys
from pathlib import Path

HEAVY = ["numba", "ray", "torch", "nuscenes", "motmetrics", "pandas", "matplotlib", "shapely"]
#: Never loaded by the tracker or the CLI's parser: the drawing stack (the ``viz`` extra).
DRAWING = ["matplotlib", "PIL"]


def _loaded(code: str, modules: list[str]) -> str:
    code += f";import sys; print([m for m in {modules!r} if m in sys.modules])"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return out.stdout.strip()


def test_import_loads_nothing_heavy():
    assert _loaded("import easypoly, easypoly.cli; easypoly.cli.build_parser()", HEAVY) == "[]"


def test_tracker_and_viz_imports_load_no_drawing_stack():
    code = (
        "import easypoly, easypoly.tracker, easypoly.pipeline, easypoly.cli, easypoly.viz, "
        "easypoly.commands.viz; easypoly.cli.build_parser()"
    )
    assert _loaded(code, DRAWING) == "[]"


def _tracker_modules() -> list[str]:
    """Every module of the package but the detection toolkit (easypoly.detect), found in the
    source tree (pkgutil's walk would import easypoly.detect to look inside it)."""
    import easypoly

    root = Path(easypoly.__file__).parent
    names = []
    for path in sorted(root.rglob("*.py")):
        parts = list(path.relative_to(root.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        if parts[1:2] != ["detect"]:
            names.append(".".join(parts))
    return names


def test_no_tracker_module_imports_torch():
    """The tracker, its readers, metrics, commands and pictures: none loads torch (a module
    whose own optional extra is absent is passed over; torch would still show if it got that
    far)."""
    modules = _tracker_modules()
    assert len(modules) > 50
    code = (
        "import importlib\n"
        f"for m in {modules!r}:\n"
        "    try:\n        importlib.import_module(m)\n    except ImportError:\n        pass\n"
        "done = True"  # _loaded appends its check to this line
    )
    assert _loaded(code, ["torch"]) == "[]"


def test_detect_without_torch_names_the_extra():
    code = (
        "import sys; sys.modules['torch'] = None\n"
        "try:\n    import easypoly.detect\nexcept ImportError as error:\n    print(error)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert "easypoly.detect needs torch" in out.stdout and "[detect]" in out.stdout


def _import_graph(root: Path) -> dict[str, set[str]]:
    """Module -> the package's modules it imports at module level (not inside functions or
    ``if TYPE_CHECKING``), read from the source tree's syntax. ``from pkg import sub`` is an
    edge to the submodule only: the package's ``__init__`` runs first for any of its modules."""
    import ast

    files = {}
    for path in root.rglob("*.py"):
        parts = list(path.relative_to(root.parent).with_suffix("").parts)
        is_package = parts[-1] == "__init__"
        files[".".join(parts[:-1] if is_package else parts)] = (path, is_package)
    graph = {}
    for name, (path, is_package) in files.items():
        package = name if is_package else name.rpartition(".")[0]
        targets = set()
        for node in ast.parse(path.read_text()).body:
            if isinstance(node, ast.Import):
                targets.update(a.name for a in node.names)
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    up = package.split(".")[: len(package.split(".")) - node.level + 1]
                    base = ".".join(up + ([base] if base else []))
                for alias in node.names:  # a submodule, or a name of the module ``base``
                    sub = f"{base}.{alias.name}"
                    targets.add(sub if sub in files else base)
        graph[name] = {t for t in targets if t in files and t != name}
    return graph


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import cycle of ``graph`` as a path of modules, or None."""
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    path: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        path.append(node)
        for nxt in sorted(graph[node]):
            if state.get(nxt) == 1:
                return path[path.index(nxt) :] + [nxt]
            if nxt not in state and (found := visit(nxt)):
                return found
        path.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state and (found := visit(node)):
            return found
    return None


def test_cycle_check_finds_a_cycle():
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b"}, "b": set()}) is None


def test_no_module_level_import_cycle():
    import easypoly

    graph = _import_graph(Path(easypoly.__file__).parent)
    assert len(graph) > 50
    assert _cycle(graph) is None


def test_documented_import_paths():
    from easypoly.eval.bootstrap import paired_bootstrap
    from easypoly.eval.nuscenes import fast
    from easypoly.eval.nuscenes_fast import evaluate_fast

    assert evaluate_fast is fast.evaluate_fast and callable(paired_bootstrap)
