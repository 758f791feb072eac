"""Error views: the fast evaluator's false positives, misses and ID switches, drawn per frame.

The verdicts (:mod:`easypoly.viz.outcomes`) are the evaluator's own matching at each class's
best-MOTA threshold (:func:`easypoly.eval.nuscenes.fast.box_outcomes`); a per-scene summary page
ranks the scenes.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from easypoly.classes import NUSCENES_TRACKING_CLASSES
from easypoly.viz._mpl import new_figure
from easypoly.viz.bev import (
    EGO_WL,
    add_layer,
    box_corners,
    heading_segments,
    rgba,
    set_polys,
)
from easypoly.viz.colors import ERROR_COLORS
from easypoly.viz.outcomes import MATCH, MISS, SWITCH, SplitErrors
from easypoly.viz.scene import SceneFrames, load_nuscenes_scene, scene_index

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from easypoly.eval.nuscenes.fast_boxes import BoxTable


@dataclass(frozen=True, eq=False)
class _Geometry:
    """Width / length, heading and id of evaluator boxes, from the scene's files."""

    wl: np.ndarray
    yaw: np.ndarray
    ids: np.ndarray


def _geometry(table: BoxTable, rows: np.ndarray, first: int, frames: list) -> _Geometry:
    """The file boxes behind the evaluator's boxes ``rows`` of ``table``: a box read from a file
    has its centre exactly (same class, same frame); an interpolated one takes the size and
    heading of its track's nearest box that was read."""
    index: dict[tuple, int] = {}
    offsets = np.cumsum([0] + [len(b) for b in frames])
    for k, boxes in enumerate(frames):
        for i, (xy, name) in enumerate(zip(boxes.xy.tolist(), boxes.label, strict=True)):
            index.setdefault((k, xy[0], xy[1], name), offsets[k] + i)
    wl = np.concatenate([b.wl for b in frames] + [np.zeros((0, 2))])
    yaw = np.concatenate([b.yaw for b in frames] + [np.zeros(0)])
    ids = np.concatenate([b.ids for b in frames] + [np.zeros(0, dtype=object)])
    names = NUSCENES_TRACKING_CLASSES
    src = np.array(
        [
            index.get(
                (int(table.frame[r]) - first, *table.xy[r].tolist(), names[table.label[r]]), -1
            )
            for r in rows
        ],
        dtype=np.int64,
    )
    found = src >= 0
    track, frame = table.track[rows], table.frame[rows]
    for j in np.flatnonzero(~found):
        same = np.flatnonzero(found & (track == track[j]))
        if len(same):
            src[j] = src[same[np.argmin(np.abs(frame[same] - frame[j]))]]
    safe = np.maximum(src, 0)
    out_wl = wl[safe] if len(wl) else np.ones((len(src), 2))
    out_yaw = yaw[safe] if len(yaw) else np.zeros(len(src))
    out_ids = ids[safe] if len(ids) else np.full(len(src), "?", dtype=object)
    out_wl[src < 0], out_yaw[src < 0], out_ids[src < 0] = 1.0, 0.0, "?"
    return _Geometry(out_wl, out_yaw, out_ids)


class ErrorView:
    """One scene's error view: the evaluator's boxes of a frame from above (matched ground truth
    grey, misses orange, identity switches purple; matched results green outlines, false
    positives red) over a timeline of the scene's FP / FN / IDS per frame; redrawn in place."""

    def __init__(
        self,
        fig: Figure,
        errors: SplitErrors,
        scene: int,
        scene_frames: SceneFrames,
        radius: float | None = 50.0,
    ) -> None:
        self.errors, self.scene, self.radius = errors, scene, radius
        self.frames = errors.scene_frames(scene)
        self.first = int(self.frames[0])
        self.ego_xy, self.ego_yaw = scene_frames.ego_xy, scene_frames.ego_yaw
        self.times = scene_frames.timestamps
        self.name = errors.scene_names[scene]
        gt_rows = np.flatnonzero(np.isin(errors.gt.frame, self.frames))
        pred_rows = np.flatnonzero(np.isin(errors.pred.frame, self.frames))
        self.gt_rows, self.pred_rows = gt_rows, pred_rows
        self.active = errors.pred_active[pred_rows]
        self.gt_geo = _geometry(errors.gt, gt_rows, self.first, scene_frames.gt)
        self.pred_geo = _geometry(errors.pred, pred_rows, self.first, scene_frames.tracks)
        grid = fig.add_gridspec(2, 1, height_ratios=(5, 1.1), hspace=0.36)
        self.ax = fig.add_subplot(grid[0])
        self.timeline = fig.add_subplot(grid[1])
        ax = self.ax
        c = ERROR_COLORS
        self.layers = {
            "gt": add_layer(ax, "poly", "gt", 1, facecolor=rgba(c["gt"], 0.3),
                            edgecolor=rgba(c["gt"], 0.9), linewidths=0.8),
            "fn": add_layer(ax, "poly", "fn", 2, facecolor=rgba(c["fn"], 0.55),
                            edgecolor=rgba(c["fn"], 1.0), linewidths=1.2),
            "ids": add_layer(ax, "poly", "ids", 2, facecolor=rgba(c["ids"], 0.55),
                             edgecolor=rgba(c["ids"], 1.0), linewidths=1.2),
            "tp": add_layer(ax, "poly", "tp", 3, facecolor="none",
                            edgecolor=rgba(c["tp"], 1.0), linewidths=1.2),
            "fp": add_layer(ax, "poly", "fp", 3, facecolor=rgba(c["fp"], 0.45),
                            edgecolor=rgba(c["fp"], 1.0), linewidths=1.2),
            "below": add_layer(ax, "poly", "below", 0.5, facecolor="none",
                               edgecolor=(0.5, 0.5, 0.5, 0.7), linewidths=0.8, linestyles="--"),
            "ego": add_layer(ax, "poly", "ego", 5, facecolor="black", edgecolor="black"),
        }  # fmt: skip
        self.heading = add_layer(ax, "line", "pred_heading", 3.1, linewidths=1.0)
        self.texts: list = []
        ax.set_aspect("equal", adjustable="box")
        ax.grid(True, linewidth=0.4, alpha=0.5)
        ax.tick_params(labelsize=8)
        ax.set_xlabel("x (m, global frame)", fontsize=9)
        ax.set_ylabel("y (m)", fontsize=9)
        self._legend()
        self._timeline()
        self.title = fig.suptitle("", fontsize=10)
        if radius is None:
            xy = np.concatenate([errors.gt.xy[gt_rows], errors.pred.xy[pred_rows[self.active]],
                                 self.ego_xy])  # fmt: skip
            ax.set_xlim(xy[:, 0].min() - 5, xy[:, 0].max() + 5)
            ax.set_ylim(xy[:, 1].min() - 5, xy[:, 1].max() + 5)

    def _legend(self) -> None:
        from matplotlib.patches import Patch

        c = ERROR_COLORS
        handles = [
            Patch(facecolor=rgba(c["gt"], 0.3)[0], edgecolor=c["gt"], label="matched truth"),
            Patch(facecolor="none", edgecolor=c["tp"], label="matched track"),
            Patch(facecolor=rgba(c["fp"], 0.45)[0], edgecolor=c["fp"], label="false positive"),
            Patch(facecolor=rgba(c["fn"], 0.55)[0], edgecolor=c["fn"], label="miss"),
            Patch(facecolor=rgba(c["ids"], 0.55)[0], edgecolor=c["ids"], label="ID switch"),
            Patch(facecolor="none", edgecolor=(0.5, 0.5, 0.5), linestyle="--",
                  label="track below threshold"),
        ]  # fmt: skip
        self.ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.07),
                       ncol=3, fontsize=7.5, frameon=False)  # fmt: skip

    def _timeline(self) -> None:
        counts = self.errors.frame_counts()
        f = self.frames
        x = np.arange(len(f))
        ax, c = self.timeline, ERROR_COLORS
        self.per_frame = {k: counts[k][f] for k in ("fp", "fn", "ids", "gt")}
        bottom = np.zeros(len(f))
        for key, label in (("fn", "miss"), ("fp", "false positive"), ("ids", "ID switch")):
            ax.bar(x, self.per_frame[key], bottom=bottom, width=0.85, color=c[key], label=label)
            bottom = bottom + self.per_frame[key]
        self.cursor = ax.axvline(0, color="black", linewidth=1.2)
        ax.set_xlim(-0.6, len(f) - 0.4)
        ax.set_xlabel("frame", fontsize=8)
        ax.set_ylabel("errors", fontsize=8)
        ax.yaxis.get_major_locator().set_params(integer=True)
        ax.tick_params(labelsize=7)

    def draw(self, k: int) -> None:
        """Show frame ``k`` (0-based, within the scene)."""
        if not 0 <= k < len(self.frames):
            raise IndexError(f"frame {k} is not in scene {self.name!r} ({len(self.frames)} frames)")
        e = self.errors
        f = self.first + k
        g = e.gt.frame[self.gt_rows] == f
        p = e.pred.frame[self.pred_rows] == f
        gs = e.gt_status[self.gt_rows]
        ps = e.pred_status[self.pred_rows]

        def corners(table, rows, geo, mask):
            return box_corners(table.xy[rows[mask]], geo.wl[mask], geo.yaw[mask])

        for key, mask in (("gt", g & (gs == MATCH)), ("fn", g & (gs == MISS)),
                          ("ids", g & (gs == SWITCH))):  # fmt: skip
            set_polys(self.layers[key], corners(e.gt, self.gt_rows, self.gt_geo, mask), None, None)
        below = p & ~self.active
        p = p & self.active
        for key, mask in (("tp", p & (ps != MISS)), ("fp", p & (ps == MISS)), ("below", below)):
            set_polys(
                self.layers[key], corners(e.pred, self.pred_rows, self.pred_geo, mask), None, None
            )
        geo = self.pred_geo
        self.heading.set_segments(
            list(heading_segments(e.pred.xy[self.pred_rows[p]], geo.wl[p], geo.yaw[p]))
        )
        colors = np.where((ps[p] == MISS)[:, None], ERROR_COLORS["fp"], ERROR_COLORS["tp"])
        self.heading.set_color(rgba(colors, 1.0) if p.any() else "none")
        ego = box_corners(self.ego_xy[k : k + 1], np.array([EGO_WL]), self.ego_yaw[k : k + 1])
        self.layers["ego"].set_verts(list(ego))
        for text in self.texts:
            text.remove()
        self.texts = []
        for j in np.flatnonzero(p & (ps == SWITCH)):  # the track that took over the object
            x, y = e.pred.xy[self.pred_rows[j]]
            self.texts.append(
                self.ax.text(
                    x,
                    y + 1.5,
                    f"id {geo.ids[j]}",
                    fontsize=7,
                    color=ERROR_COLORS["ids"],
                    ha="center",
                    clip_on=True,
                    zorder=9,
                )  # fmt: skip
            )
        if self.radius is not None:
            cx, cy = self.ego_xy[k]
            self.ax.set_xlim(cx - self.radius, cx + self.radius)
            self.ax.set_ylim(cy - self.radius, cy + self.radius)
        self.cursor.set_xdata([k, k])
        n_fp, n_fn, n_ids = (int(self.per_frame[key][k]) for key in ("fp", "fn", "ids"))
        t = self.times[k] - self.times[0]
        self.title.set_text(
            f"{self.name}   frame {k} (0-{len(self.frames) - 1})   t = {t:.1f} s   "
            f"FP {n_fp}   FN {n_fn}   IDS {n_ids}\n"
            "the fast evaluator's matching at each class's best-MOTA score threshold"
        )

    def counts(self, k: int) -> dict[str, int]:
        """The evaluator's FP, FN and IDS of frame ``k`` of the scene."""
        return {key: int(self.per_frame[key][k]) for key in ("fp", "fn", "ids")}


def error_figure(
    errors: SplitErrors,
    scene: str | int = 0,
    *,
    scene_frames: SceneFrames | None = None,
    radius: float | None = 50.0,
    dpi: float = 100,
) -> tuple[Figure, ErrorView]:
    """A new figure holding an :class:`ErrorView` of ``scene`` (name or index; not drawn yet);
    ``scene_frames`` is the scene's :func:`~easypoly.viz.scene.load_nuscenes_scene` (loaded
    from ``errors.source`` when None)."""
    s = scene_index(errors.scene_names, scene)
    if scene_frames is None:
        dataroot, version, split, results = errors.source
        scene_frames = load_nuscenes_scene(dataroot, version, split, results, s)
    fig = new_figure(6.4, 7.6, dpi=dpi)
    view = ErrorView(fig, errors, s, scene_frames, radius)
    fig.subplots_adjust(left=0.12, right=0.97, bottom=0.07, top=0.94)
    return fig, view


def plot_errors(
    errors: SplitErrors,
    scene: str | int = 0,
    frame: int = 0,
    *,
    scene_frames: SceneFrames | None = None,
    radius: float | None = 50.0,
    dpi: float = 100,
) -> Figure:
    """Draw the error view of frame ``frame`` of ``scene`` (see :class:`ErrorView`); the box
    layers are collections named ``gt``, ``fn``, ``ids``, ``tp``, ``fp``, ``below`` (results
    under their class's threshold, which the evaluator ignores), ``ego``."""
    fig, view = error_figure(errors, scene, scene_frames=scene_frames, radius=radius, dpi=dpi)
    view.draw(frame)
    return fig


def plot_error_summary(errors: SplitErrors, top: int = 20, dpi: float = 100) -> Figure:
    """A per-scene summary page, worst scenes first (lowest scene MOTA): stacked FN / FP / IDS
    bars with the scene's MOTA, beside a map of the errors of every frame of those scenes."""
    c = errors.scene_counts()
    order = errors.worst_scenes()[:top]
    n = len(order)
    fig = new_figure(11, 1.0 + 0.3 * max(n, 4), dpi=dpi)
    fig.set_layout_engine("constrained")
    grid = fig.add_gridspec(1, 2, width_ratios=(1.1, 1.6))
    bars: Axes = fig.add_subplot(grid[0])
    heat: Axes = fig.add_subplot(grid[1], sharey=bars)
    y = np.arange(n)
    left = np.zeros(n)
    for key, label in (("fn", "miss"), ("fp", "false positive"), ("ids", "ID switch")):
        values = c[key][order]
        bars.barh(y, values, left=left, height=0.75, color=ERROR_COLORS[key],
                              label=label)  # fmt: skip
        left = left + values
    bars.set_yticks(y, [errors.scene_names[s] for s in order], fontsize=7)
    for yi, s in zip(y, order, strict=True):
        bars.text(left[yi], yi, f" MOTA {c['mota'][s]:.2f}", va="center", fontsize=6.5)
    bars.invert_yaxis()
    bars.set_xlim(0, left.max(initial=1) * 1.35 + 1)
    bars.set_xlabel("errors in the scene (count)", fontsize=8)
    bars.tick_params(axis="x", labelsize=7)
    bars.legend(fontsize=7, loc="lower right")
    counts = errors.frame_counts()
    per_frame = counts["fp"] + counts["fn"] + counts["ids"]
    width = max((len(errors.scene_frames(s)) for s in order), default=1)
    grid_values = np.full((n, width), np.nan)
    for row, s in enumerate(order):
        f = errors.scene_frames(s)
        grid_values[row, : len(f)] = per_frame[f]
    image = heat.imshow(grid_values, aspect="auto", cmap="Reds", interpolation="nearest",
                        extent=(-0.5, width - 0.5, n - 0.5, -0.5))  # fmt: skip
    image.set_gid("summary_heat")
    heat.tick_params(axis="y", labelleft=False)
    heat.tick_params(axis="x", labelsize=7)
    heat.set_xlabel("frame", fontsize=8)
    fig.colorbar(image, ax=heat, fraction=0.04, pad=0.01).set_label("FP + FN + IDS", fontsize=7)
    s = errors.summary
    fig.suptitle(
        f"{len(errors.scene_names)} scenes, worst {n} first (scene MOTA = 1 - errors / GT at each "
        f"class's best-MOTA threshold); mean class MOTA {s['mota']:.3f}, FP {s['fp']:.0f}, "
        f"FN {s['fn']:.0f}, IDS {s['ids']:.0f}",
        fontsize=9,
    )
    return fig
