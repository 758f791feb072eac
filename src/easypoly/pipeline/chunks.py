"""What every engine shares: SceneError, running a chunk of scenes, chunking, in-order results."""

from __future__ import annotations

import traceback
from collections.abc import Callable, Sequence

from easypoly.errors import EasyPolyError
from easypoly.pipeline.scene import SceneInput, SceneResult, as_config, run_scene

#: ``run_scenes(progress=...)``: called with the number of scenes just finished
Progress = Callable[[int], object]


class SceneError(EasyPolyError):
    """Tracking one scene failed; ``scene`` names it, ``worker_traceback`` is the original trace."""

    def __init__(self, scene: str, error: str, worker_traceback: str = "") -> None:
        super().__init__(f"scene {scene}: {error}")
        self.scene = scene
        self.error = error
        self.worker_traceback = worker_traceback

    def __reduce__(self):
        return (SceneError, (self.scene, self.error, self.worker_traceback))


def _run_one(config, scene: SceneInput) -> SceneResult:
    """``run_scene`` with any exception turned into a :class:`SceneError` naming the scene."""
    try:
        return run_scene(config, scene)
    except SceneError:
        raise
    except Exception as error:
        raise SceneError(
            scene.name, f"{type(error).__name__}: {error}", traceback.format_exc()
        ) from error


def _run_chunk(
    config, scenes: list[SceneInput], progress: Progress | None = None
) -> list[SceneResult]:
    config = as_config(config)
    results = []
    for scene in scenes:
        results.append(_run_one(config, scene))
        if progress is not None:
            progress(1)
    return results


def _chunks(scenes: Sequence[SceneInput], parts: int) -> list[list[SceneInput]]:
    """Split into at most ``parts`` contiguous chunks of near-equal size, order kept."""
    parts = max(1, min(parts, len(scenes)))
    bounds = [round(i * len(scenes) / parts) for i in range(parts + 1)]
    return [list(scenes[a:b]) for a, b in zip(bounds[:-1], bounds[1:], strict=True) if b > a]


def _in_order(n: int, get, is_done, wait_some, size, progress: Progress | None) -> list:
    """The results of ``n`` pending jobs (each a list: ``get(j)``, which blocks until job j is
    done and raises its error), concatenated in job order: the first failure in that order
    raises once the jobs before it have succeeded, as collecting them one by one would.
    Meanwhile ``progress`` gets ``size(j)`` for each job as it finishes, in whatever order they
    do: ``is_done(j)`` says whether job j is done, ``wait_some(pending)`` blocks until some of
    the ``pending`` jobs are and returns them."""
    results: list = []
    pending = set(range(n))
    for k in range(n):
        while progress is not None and k in pending:
            done = [k] if is_done(k) else wait_some(pending)
            for j in done:
                pending.discard(j)
                progress(size(j))
        results.extend(get(k))
    return results
