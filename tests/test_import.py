"""``import easypoly`` stays light: no devkit, numba, Ray, torch, pandas or matplotlib; the
tracker, the pipeline, the command line and even ``easypoly.viz`` load no matplotlib until a
picture is drawn."""

import subprocess
import sys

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
