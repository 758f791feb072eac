"""Per-scene progress from ``run_scenes``: every engine reports each scene once, in this
thread, and the results are those of a run without progress."""

from __future__ import annotations

import threading

import pytest
from test_pipeline_executors import broken_scene, canonical

from easypoly.config import load_config
from easypoly.pipeline.chunks import _in_order
from easypoly.pipeline.executors import SceneError, run_scenes


class Counter:
    def __init__(self) -> None:
        self.steps: list[int] = []
        self.threads: set[str] = set()

    def __call__(self, n: int) -> None:
        self.steps.append(n)
        self.threads.add(threading.current_thread().name)


@pytest.mark.parametrize(("engine", "workers"), [("serial", 1), ("process", 2), ("process", 3)])
def test_progress_counts_every_scene_and_changes_nothing(scenes, engine, workers):
    config = load_config("easypoly")
    plain = run_scenes(config, scenes, engine=engine, workers=workers)
    counter = Counter()
    watched = run_scenes(config, scenes, engine=engine, workers=workers, progress=counter)
    assert canonical(watched) == canonical(plain)
    assert sum(counter.steps) == len(scenes)
    assert counter.threads == {threading.main_thread().name}
    if engine == "serial":
        assert counter.steps == [1] * len(scenes)


def test_progress_keeps_the_first_error_in_scene_order(scenes):
    config = load_config("easypoly")
    counter = Counter()
    with pytest.raises(SceneError, match="scene-broken"):
        run_scenes(config, [scenes[0], broken_scene(), scenes[1]], engine="process", workers=2,
                   progress=counter)  # fmt: skip


def test_in_order_reports_as_jobs_finish_but_collects_in_order():
    finished = {2, 0}
    later = [1]
    seen = []

    def wait_some(pending):
        j = later.pop()
        finished.add(j)
        return [j]

    out = _in_order(3, lambda j: [j * 10], finished.__contains__, wait_some, lambda j: j + 1,
                    seen.append)  # fmt: skip
    assert out == [0, 10, 20]
    assert sorted(seen) == [1, 2, 3] and seen[0] == 1  # job 0 first (done), then 1, then 2


def test_ray_progress(scenes):
    ray = pytest.importorskip("ray", reason="the optional 'ray' extra is not installed")
    config = load_config("easypoly")
    serial = run_scenes(config, scenes, engine="serial")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        counter = Counter()
        remote = run_scenes(config, scenes, engine="ray", workers=3, progress=counter)
        assert canonical(remote) == canonical(serial)
        assert sum(counter.steps) == len(scenes) and len(counter.steps) == 3
    finally:
        ray.shutdown()
