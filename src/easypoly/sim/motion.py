"""Motion of the synthetic world's agents: curvature profiles, car following, pedestrian walks."""

from __future__ import annotations

import numpy as np

from easypoly.sim.truth import HEADWAY, KEY_DT, MIN_GAP, SUBSTEPS


def _curvature(
    s: np.ndarray, s_turn: np.ndarray, phi: np.ndarray, radius: np.ndarray
) -> np.ndarray:
    """Trapezoidal curvature (1/m) at arc length ``s``: ramp, arc, ramp; total turn ``phi``."""
    arc = radius * np.abs(phi)
    ramp = np.minimum(0.4 * arc, 6.0)
    k_max = np.divide(phi, arc - ramp, out=np.zeros_like(phi), where=arc > 0)
    u = s - s_turn
    shape = np.clip(np.minimum(u, arc - u) / np.maximum(ramp, 1e-9), 0.0, 1.0)
    return np.where((u > 0) & (u < arc), k_max * shape, 0.0)


class _Traffic:
    """Lane neighbours of path agents: each agent's nearest same-lane agent ahead.

    Agents are grouped by scene and by heading rounded to the road axes; within a group they are
    sorted along that axis, and each is compared with the next ``LOOK_AHEAD`` of its group.
    """

    LOOK_AHEAD = 6

    def __init__(self, scene: np.ndarray, size: np.ndarray) -> None:
        self.scene = scene
        self.half_w, self.half_l = size[:, 0] / 2, size[:, 1] / 2

    def pairs(self, x, y, yaw, valid) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Candidate pairs (i, j ahead of i): indices, distance along the axis, lane overlap."""
        axis = np.round(yaw / (np.pi / 2)).astype(np.int64) % 4
        ux, uy = np.cos(axis * np.pi / 2), np.sin(axis * np.pi / 2)
        along, lateral = x * ux + y * uy, -x * uy + y * ux
        key = np.where(valid, self.scene * 4 + axis, -1)
        order = np.lexsort((along, key))
        n = len(order)
        i_all, j_all = [], []
        for k in range(1, self.LOOK_AHEAD + 1):
            i, j = order[: n - k], order[k:]
            same = (key[i] == key[j]) & (key[i] >= 0)
            i_all.append(i[same])
            j_all.append(j[same])
        i, j = np.concatenate(i_all), np.concatenate(j_all)
        in_lane = np.abs(lateral[j] - lateral[i]) < self.half_w[i] + self.half_w[j] + 0.2
        gap = along[j] - along[i] - self.half_l[i] - self.half_l[j]
        return i[in_lane], j[in_lane], gap[in_lane], in_lane[in_lane]

    def gap_ahead(self, x, y, yaw, valid) -> np.ndarray:
        """(N,) bumper gap to the nearest same-lane agent ahead (m; inf when none)."""
        i, _, gap, _ = self.pairs(x, y, yaw, valid)
        out = np.full(len(x), np.inf)
        np.minimum.at(out, i, gap)
        return out

    def overlapping(self, x, y, yaw) -> np.ndarray:
        """(N,) True for the later-drawn agent of every pair closer than 1 m at the start."""
        i, j, gap, _ = self.pairs(x, y, yaw, np.ones(len(x), bool))
        out = np.zeros(len(x), bool)
        clash = gap < 1.0
        out[np.maximum(i[clash], j[clash])] = True
        return out


def simulate_paths(a: dict[str, np.ndarray], n_key: int) -> dict[str, np.ndarray]:
    """Integrate path agents with the kinematic bicycle model and car following.

    Returns key-frame states (N, T) and ``valid`` (N,): False for agents drawn overlapping an
    earlier agent of their scene (and for trailers of such tractors), which are left out.
    """
    n = len(a["cat"])
    dt = KEY_DT / SUBSTEPS
    x, y = a["p0"][:, 0].copy(), a["p0"][:, 1].copy()
    yaw, v, s = a["h0"].copy(), a["v0"].copy(), np.zeros(n)
    arc = a["radius"] * np.abs(a["phi"])
    v_curve = np.sqrt(2.5 * a["radius"])
    traffic = _Traffic(a["scene"], a["size"])
    trailer = a["parent"] >= 0
    valid = ~traffic.overlapping(x, y, yaw)
    valid[trailer] &= valid[a["parent"][trailer]]
    out = {k: np.zeros((n, n_key)) for k in ("x", "y", "yaw", "vx", "vy", "speed")}
    out["valid"] = valid
    for step in range((n_key - 1) * SUBSTEPS + 1):
        t = step * dt
        kappa = _curvature(s, a["s_turn"], a["phi"], a["radius"])
        beta = np.arctan(0.5 * a["size"][:, 1] * 0.6 * kappa)
        if step % SUBSTEPS == 0:
            j = step // SUBSTEPS
            out["x"][:, j], out["y"][:, j], out["yaw"][:, j] = x, y, yaw
            out["vx"][:, j], out["vy"][:, j] = v * np.cos(yaw + beta), v * np.sin(yaw + beta)
            out["speed"][:, j] = v
        target = np.where(t < a["t_change"], a["v_c1"], a["v_c2"])
        target = np.where((t >= a["t_stop"]) & (t < a["t_stop"] + a["d_stop"]), 0.0, target)
        near_turn = (s > a["s_turn"] - 20.0) & (s < a["s_turn"] + arc)
        target = np.where(near_turn, np.minimum(target, v_curve), target)
        gap = traffic.gap_ahead(x, y, yaw, valid)
        target = np.minimum(target, np.maximum(gap - MIN_GAP, 0.0) / HEADWAY)
        accel = np.clip(0.8 * (target - v), np.where(gap < 3 * MIN_GAP, -8.0, -4.0), 2.0)
        v = np.maximum(v + accel * dt, 0.0)
        v[trailer] = v[a["parent"][trailer]]
        x += v * np.cos(yaw + beta) * dt
        y += v * np.sin(yaw + beta) * dt
        yaw = yaw + v * np.cos(beta) * kappa * dt
        s += v * dt
    return out


def simulate_peds(a: dict[str, np.ndarray], n_key: int) -> dict[str, np.ndarray]:
    """Integrate pedestrians (unicycle with turn and stop events); followers copy leaders."""
    n = len(a["cat"])
    dt = KEY_DT / SUBSTEPS
    x, y, h = a["p0"][:, 0].copy(), a["p0"][:, 1].copy(), a["h0"].copy()
    v = a["v"].copy()
    out = {k: np.zeros((n, n_key)) for k in ("x", "y", "yaw", "vx", "vy", "speed")}
    for step in range((n_key - 1) * SUBSTEPS + 1):
        t = step * dt
        if step % SUBSTEPS == 0:
            j = step // SUBSTEPS
            out["x"][:, j], out["y"][:, j], out["yaw"][:, j] = x, y, h
            out["vx"][:, j], out["vy"][:, j] = v * np.cos(h), v * np.sin(h)
            out["speed"][:, j] = v
        turning = (t >= a["t_turn"]) & (t < a["t_turn"] + a["d_turn"])
        h = h + np.sum(turning * a["dh"] / a["d_turn"], axis=1) * dt
        stopped = np.any((t >= a["t_stop"]) & (t < a["t_stop"] + a["d_stop"]), axis=1)
        v = v + np.clip(np.where(stopped, 0.0, a["v"]) - v, -1.5 * dt, 1.0 * dt)
        x += v * np.cos(h) * dt
        y += v * np.sin(h) * dt
    follower = np.flatnonzero(a["group"] >= 0)
    if len(follower):
        lead = a["group"][follower]
        c, s_ = np.cos(out["yaw"][lead]), np.sin(out["yaw"][lead])
        ox, oy = a["offset"][follower, 0:1], a["offset"][follower, 1:2]
        out["x"][follower] = out["x"][lead] + c * ox - s_ * oy
        out["y"][follower] = out["y"][lead] + s_ * ox + c * oy
        out["yaw"][follower] = out["yaw"][lead]
        for k in ("vx", "vy", "speed"):
            out[k][follower] = out[k][lead]
        a["birth"][follower] = a["birth"][lead]
        a["death"][follower] = a["death"][lead]
    return out
