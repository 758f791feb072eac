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
