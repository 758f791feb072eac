"""Scene-level execution: :func:`run_scene` tracks one scene (pure, picklable arguments) and
:func:`run_scenes` runs many serially, in a process pool or on Ray, with identical results;
:func:`assign_global_ids` merges them with ids unique across the output."""

from easypoly.pipeline.executors import (
    ENGINES,
    SceneError,
    default_workers,
    plan_workers,
    run_scenes,
)
from easypoly.pipeline.scene import SceneInput, SceneResult, assign_global_ids, run_scene

__all__ = [
    "ENGINES",
    "SceneError",
    "SceneInput",
    "SceneResult",
    "assign_global_ids",
    "default_workers",
    "plan_workers",
    "run_scene",
    "run_scenes",
]
