"""Pictures of tracking results for people and notebooks (the ``viz`` extra: matplotlib).

Importing this package loads no matplotlib; the drawing functions import it when called and
draw on the Agg canvas (headless; a notebook shows the returned figure)::

    from easypoly.viz import load_nuscenes_scene, plot_frame
    scene = load_nuscenes_scene("world", "v1.0-synth", "synth_val", "runs/tracks.json", 0)
    plot_frame(scene.select(min_score=0.3), 20)

- :func:`plot_frame`, :func:`animate_scene`: bird's-eye views (:mod:`easypoly.viz.bev`) of a
  scene from :func:`load_nuscenes_scene` or :func:`load_kitti_sequence`;
- :func:`split_errors`, :func:`plot_errors`, :func:`animate_errors`,
  :func:`plot_error_summary`: the fast evaluator's false positives, misses and identity
  switches (:mod:`easypoly.viz.outcomes`, drawn by :mod:`easypoly.viz.errors`);
- :func:`metric_curves`, :func:`plot_curves`: per-class metric curves against the recall
  threshold (:mod:`easypoly.viz.curves`);
- :func:`save_png`: write a figure (small palette PNG, atomically).
"""

from easypoly.viz._mpl import save_png
from easypoly.viz.animate import animate_errors, animate_scene
from easypoly.viz.bev import layer, plot_frame
from easypoly.viz.colors import track_colors
from easypoly.viz.curves import metric_curves, plot_curves
from easypoly.viz.errors import plot_error_summary, plot_errors
from easypoly.viz.outcomes import SplitErrors, split_errors
from easypoly.viz.scene import FrameBoxes, SceneFrames, load_kitti_sequence, load_nuscenes_scene

__all__ = [
    "FrameBoxes",
    "SceneFrames",
    "SplitErrors",
    "animate_errors",
    "animate_scene",
    "layer",
    "load_kitti_sequence",
    "load_nuscenes_scene",
    "metric_curves",
    "plot_curves",
    "plot_error_summary",
    "plot_errors",
    "plot_frame",
    "save_png",
    "split_errors",
    "track_colors",
]
