"""Bird's-eye views of a scene: tracks coloured by id, headings, trails, ground truth, ego pose.

Every layer is one matplotlib collection (a PolyCollection of boxes, LineCollections of headings
and trails), named by its gid, so a crowded frame costs no more artists than an empty one.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from easypoly.viz._mpl import new_figure
from easypoly.viz.colors import track_colors
from easypoly.viz.scene import FrameBoxes, SceneFrames

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

#: Where the ground truth goes: under the tracks (grey), in a panel beside them, or nowhere.
GT_MODES = ("under", "beside", "none")
#: Ego box drawn at the ego pose (width, length; m).
EGO_WL = (1.9, 4.6)
GT_FACE = (0.55, 0.55, 0.55, 0.35)
GT_EDGE = (0.35, 0.35, 0.35, 0.9)
TRACK_ALPHA = 0.28


def box_corners(xy: np.ndarray, wl: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """(N, 4, 2) corners (front-left, rear-left, rear-right, front-right) of boxes with centres
    ``xy`` (N, 2), width / length ``wl`` (N, 2) and headings ``yaw`` (N,)."""
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    wl = np.asarray(wl, dtype=np.float64).reshape(-1, 2)
    c, s = np.cos(yaw), np.sin(yaw)
    hl, hw = 0.5 * wl[:, 1], 0.5 * wl[:, 0]
    along = np.array([1.0, -1.0, -1.0, 1.0])
    across = np.array([1.0, 1.0, -1.0, -1.0])
    lx = along[None, :] * hl[:, None]
    ly = across[None, :] * hw[:, None]
    x = xy[:, :1] + c[:, None] * lx - s[:, None] * ly
    y = xy[:, 1:] + s[:, None] * lx + c[:, None] * ly
    return np.stack([x, y], axis=-1)


def heading_segments(xy: np.ndarray, wl: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """(N, 2, 2) segments from each box's centre to the middle of its front edge."""
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    half = 0.5 * np.asarray(wl, dtype=np.float64).reshape(-1, 2)[:, 1]
    tip = xy + half[:, None] * np.stack([np.cos(yaw), np.sin(yaw)], axis=-1)
    return np.stack([xy, tip], axis=1)


def rgba(rgb: np.ndarray, alpha: float) -> np.ndarray:
    """(N, 4) colours from (N, 3) RGB and one alpha."""
    rgb = np.asarray(rgb, dtype=np.float64).reshape(-1, 3)
    return np.concatenate([rgb, np.full((len(rgb), 1), alpha)], axis=1)


def add_layer(ax: Axes, kind: str, gid: str, zorder: float, **style):
    """An empty PolyCollection (``kind`` "poly") or LineCollection ("line") on ``ax``, named
    ``gid`` (the tests and :func:`layer` find it by that name)."""
    from matplotlib.collections import LineCollection, PolyCollection

    cls = PolyCollection if kind == "poly" else LineCollection
    coll = cls([], zorder=zorder, **style)
    coll.set_gid(gid)
    ax.add_collection(coll)
    return coll


def layer(fig_or_ax, gid: str):
    """The collection named ``gid`` in a figure or axes (None when there is none)."""
    axes = fig_or_ax.axes if hasattr(fig_or_ax, "add_subplot") else [fig_or_ax]
    for ax in axes:
        for coll in ax.collections:
            if coll.get_gid() == gid:
                return coll
    return None


def set_polys(coll, verts: np.ndarray, face: np.ndarray | None, edge: np.ndarray | None) -> None:
    """Replace a PolyCollection's polygons (N, V, 2) and per-polygon colours."""
    coll.set_verts(list(verts))
    if face is not None:
        coll.set_facecolor(face if len(verts) else "none")
    if edge is not None:
        coll.set_edgecolor(edge if len(verts) else "none")


class EgoLayer:
    """The ego box, its heading and its path so far."""

    def __init__(self, ax: Axes, scene: SceneFrames) -> None:
        self.scene = scene
        self.box = add_layer(ax, "poly", "ego", 5, facecolor="black", edgecolor="black")
        self.path = add_layer(
            ax, "line", "ego_path", 4, colors=[(0, 0, 0, 0.6)], linewidths=1.0, linestyles="--"
        )

    def draw(self, k: int) -> None:
        xy = self.scene.ego_xy[k : k + 1]
        yaw = self.scene.ego_yaw[k : k + 1]
        self.box.set_verts(list(box_corners(xy, np.array([EGO_WL]), yaw)))
        self.path.set_segments([self.scene.ego_xy[: k + 1]] if k > 0 else [])


class BoxLayer:
    """Boxes (one PolyCollection), their headings (one LineCollection) and optionally their ids
    (text), coloured per track or in one colour."""

    def __init__(self, ax: Axes, gid: str, zorder: float, per_track: bool, show_ids: bool):
        self.ax = ax
        self.per_track = per_track
        self.show_ids = show_ids
        self.boxes = add_layer(ax, "poly", gid, zorder, linewidths=1.2)
        self.heading = add_layer(ax, "line", f"{gid}_heading", zorder + 0.1, linewidths=1.2)
        self.texts: list = []

    def draw(self, boxes: FrameBoxes) -> None:
        corners = box_corners(boxes.xy, boxes.wl, boxes.yaw)
        if self.per_track:
            rgb = track_colors(boxes.ids)
            face, edge = rgba(rgb, TRACK_ALPHA), rgba(rgb, 1.0)
        else:
            face = np.tile(GT_FACE, (len(boxes), 1))
            edge = np.tile(GT_EDGE, (len(boxes), 1))
        set_polys(self.boxes, corners, face, edge)
        self.heading.set_segments(list(heading_segments(boxes.xy, boxes.wl, boxes.yaw)))
        self.heading.set_color(edge if len(boxes) else "none")
        for text in self.texts:
            text.remove()
        self.texts = []
        if self.show_ids:
            for (x, y), tid in zip(boxes.xy, boxes.ids, strict=True):
                short = tid if len(tid) <= 6 else tid[:6]
                self.texts.append(self.ax.text(x, y, short, fontsize=6, clip_on=True, zorder=9))


class TrailLayer:
    """Past positions of the tracks present in a frame, one polyline per track."""

    def __init__(self, ax: Axes, frames: list[FrameBoxes], length: int, gid: str = "trails"):
        self.length = length
        self.coll = add_layer(ax, "line", gid, 2.5, linewidths=1.0)
        codes: dict[str, int] = {}
        self.frame = np.concatenate(
            [np.full(len(b), k, dtype=np.int64) for k, b in enumerate(frames)] or [np.zeros(0)]
        ).astype(np.int64)
        ids = [i for b in frames for i in b.ids]
        self.code = np.array([codes.setdefault(i, len(codes)) for i in ids], dtype=np.int64)
        self.xy = np.concatenate([b.xy for b in frames] or [np.zeros((0, 2))])
        self.names = np.array(list(codes), dtype=object)

    def draw(self, k: int, boxes: FrameBoxes) -> None:
        if self.length <= 0 or not len(boxes):
            self.coll.set_segments([])
            return
        codes = self.code[(self.frame == k)]
        rows = np.flatnonzero(
            (self.frame >= k - self.length) & (self.frame <= k) & np.isin(self.code, codes)
        )
        rows = rows[np.lexsort((self.frame[rows], self.code[rows]))]
        cut = np.flatnonzero(np.diff(self.code[rows])) + 1
        parts = [p for p in np.split(rows, cut) if len(p) > 1]
        self.coll.set_segments([self.xy[p] for p in parts])
        colors = track_colors(self.names[[self.code[p[0]] for p in parts]])
        self.coll.set_color(rgba(colors, 0.8) if parts else "none")


class BevView:
    """A bird's-eye view of a scene on one axes (ground truth under the tracks, or none) or two
    (ground truth beside the tracks), redrawn in place frame after frame: an animation changes
    the collections' data, never the artists."""

    def __init__(
        self,
        axes: list[Axes],
        scene: SceneFrames,
        *,
        gt: str = "under",
        trail: int = 10,
        radius: float | None = 50.0,
        show_ids: bool = False,
        figure_title: bool = True,
    ) -> None:
        if gt not in GT_MODES:
            raise ValueError(f"gt must be one of {', '.join(GT_MODES)}, got {gt!r}")
        if (gt == "beside") != (len(axes) == 2):
            raise ValueError("gt='beside' draws on two axes, the other modes on one")
        self.scene, self.gt_mode, self.radius = scene, gt, radius
        self.axes = axes
        track_ax = axes[-1]
        self.gt_layer = None
        if gt != "none":
            gt_ax = axes[0]
            self.gt_layer = BoxLayer(gt_ax, "gt", 1, per_track=gt == "beside", show_ids=False)
        self.tracks = BoxLayer(track_ax, "tracks", 3, per_track=True, show_ids=show_ids)
        self.trails = TrailLayer(track_ax, scene.tracks, trail)
        self.gt_trails = (
            TrailLayer(axes[0], scene.gt, trail, "gt_trails") if gt == "beside" else None
        )
        self.egos = [EgoLayer(ax, scene) for ax in axes]
        for ax in axes:
            ax.set_aspect("equal", adjustable="box")
            ax.grid(True, linewidth=0.4, alpha=0.5)
            ax.set_xlabel(f"x (m, {scene.frame_name} frame)")
            ax.tick_params(labelsize=8)
        axes[0].set_ylabel("y (m)")
        if gt == "beside":
            axes[0].set_title("ground truth", fontsize=10)
            axes[1].set_title("tracks", fontsize=10)
        if figure_title:
            self.title = axes[0].figure.suptitle("", fontsize=10)
        else:
            self.title = track_ax.set_title("", fontsize=8)
        self._legend(track_ax)
        if radius is None:
            self._fit_all()

    def _legend(self, ax: Axes) -> None:
        from matplotlib.lines import Line2D
        from matplotlib.patches import Patch

        handles = [Patch(facecolor=(0.2, 0.5, 0.9, TRACK_ALPHA), edgecolor=(0.2, 0.5, 0.9),
                         label="track (colour = id)")]  # fmt: skip
        if self.gt_mode == "under":
            handles.append(Patch(facecolor=GT_FACE, edgecolor=GT_EDGE, label="ground truth"))
        handles.append(Line2D([], [], color="black", linestyle="--", label="ego path"))
        ax.legend(
            handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.09), ncol=len(handles),
            fontsize=8, frameon=False,
        )  # fmt: skip

    def _fit_all(self) -> None:
        pts = [self.scene.ego_xy] + [b.xy for b in self.scene.tracks + self.scene.gt]
        xy = np.concatenate(pts)
        lo, hi = xy.min(axis=0) - 5, xy.max(axis=0) + 5
        for ax in self.axes:
            ax.set_xlim(lo[0], hi[0])
            ax.set_ylim(lo[1], hi[1])

    def draw(self, k: int) -> None:
        """Show frame ``k`` (0-based)."""
        scene = self.scene
        if not 0 <= k < len(scene):
            raise IndexError(f"frame {k} is not in scene {scene.name!r} ({len(scene)} frames)")
        tracks = scene.tracks[k]
        self.tracks.draw(tracks)
        self.trails.draw(k, tracks)
        if self.gt_layer is not None:
            self.gt_layer.draw(scene.gt[k])
        if self.gt_trails is not None:
            self.gt_trails.draw(k, scene.gt[k])
        for ego in self.egos:
            ego.draw(k)
        if self.radius is not None:
            cx, cy = scene.ego_xy[k]
            for ax in self.axes:
                ax.set_xlim(cx - self.radius, cx + self.radius)
                ax.set_ylim(cy - self.radius, cy + self.radius)
        t = scene.timestamps[k] - scene.timestamps[0]
        self.title.set_text(
            f"{scene.name}   frame {k} (0-{len(scene) - 1})   t = {t:.1f} s   "
            f"{len(tracks)} tracks   {len(scene.gt[k])} ground-truth boxes"
        )


def bev_figure(
    scene: SceneFrames, *, gt: str = "under", dpi: float = 100, size: float = 6.4, **view
) -> tuple[Figure, BevView]:
    """A new figure holding a :class:`BevView` of ``scene`` (not drawn yet)."""
    n = 2 if gt == "beside" else 1
    fig = new_figure(size * n, size + 0.6, dpi=dpi)
    axes = list(fig.subplots(1, n, squeeze=False)[0])
    bev = BevView(axes, scene, gt=gt, **view)
    fig.subplots_adjust(left=0.11 / n, right=1 - 0.03 / n, bottom=0.14, top=0.93, wspace=0.15)
    return fig, bev


def plot_frame(
    scene: SceneFrames,
    frame: int = 0,
    *,
    gt: str = "under",
    trail: int = 10,
    radius: float | None = 50.0,
    show_ids: bool = False,
    ax: Axes | None = None,
    dpi: float = 100,
) -> Figure:
    """Draw frame ``frame`` of ``scene`` (see :mod:`easypoly.viz.scene` for the loaders).

    Tracks are boxes with a heading line, edge and fill in their track's stable colour, with a
    trail of their last ``trail`` positions; ground truth in grey ``under`` the tracks, in a
    panel ``beside`` them, or ``none``; the ego box and path in black. The view is the square of
    half-side ``radius`` m about the ego (None: the whole scene). With ``ax``, draws into that
    axes (``gt`` under or none) and returns its figure. The layers are collections named
    ``tracks``, ``tracks_heading``, ``trails``, ``gt``, ``gt_heading``, ``ego``, ``ego_path``
    (:func:`layer` finds them)."""
    if ax is not None:
        if gt == "beside":
            raise ValueError("gt='beside' needs a figure of its own (ax=None)")
        view = BevView(
            [ax], scene, gt=gt, trail=trail, radius=radius, show_ids=show_ids, figure_title=False
        )
        view.draw(frame)
        return ax.figure
    fig, view = bev_figure(scene, gt=gt, dpi=dpi, trail=trail, radius=radius, show_ids=show_ids)
    view.draw(frame)
    return fig
