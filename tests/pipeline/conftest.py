"""Small scene inputs shared by the pipeline tests."""

from __future__ import annotations

import pytest
from scenes import make_scene

from easypoly.pipeline.scene import SceneInput


@pytest.fixture(scope="module")
def scenes() -> list[SceneInput]:
    return [make_scene(f"scene-{i:04d}", seed=i) for i in range(6)]
