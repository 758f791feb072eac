"""Agent tables of the synthetic world (columns appended group by group) and drawing helpers."""

from __future__ import annotations

import numpy as np

from easypoly.sim.truth import CAT, CATEGORIES

_INT_COLS = ("scene", "cat", "kind", "group")
PED_COLS = {
    "scene": (),
    "cat": (),
    "size": (3,),
    "p0": (2,),
    "h0": (),
    "v": (),
    "t_turn": (3,),
    "d_turn": (3,),
    "dh": (3,),
    "t_stop": (2,),
    "d_stop": (2,),
    "birth": (),
    "death": (),
    "group": (),
    "offset": (2,),
}
STATIC_COLS = {"scene": (), "cat": (), "size": (3,), "xy": (2,), "yaw": (), "kind": (), "rack": ()}


class Agents:
    """Column lists of agent parameters, appended group by group, concatenated at the end.

    ``schema`` (column -> trailing shape) gives the empty arrays when no agent was added.
    """

    def __init__(self, schema: dict[str, tuple[int, ...]] | None = None) -> None:
        self.schema = schema or {}
        self.cols: dict[str, list[np.ndarray]] = {}
        self.count = 0

    def add(self, **cols: np.ndarray) -> None:
        for key, value in cols.items():
            self.cols.setdefault(key, []).append(np.asarray(value))
        self.count += len(cols["cat"])

    def __len__(self) -> int:
        return self.count

    def arrays(self) -> dict[str, np.ndarray]:
        if not self.cols:
            return {
                k: np.zeros(
                    (0, *shape),
                    dtype=np.int64 if k in _INT_COLS else bool if k == "rack" else float,
                )
                for k, shape in self.schema.items()
            }
        return {k: np.concatenate(v) for k, v in self.cols.items()}


def draw_sizes(rng: np.random.Generator, cat: np.ndarray) -> np.ndarray:
    mean = np.array([c[2] for c in CATEGORIES])[cat]
    sd = np.array([c[3] for c in CATEGORIES])[cat]
    common = rng.normal(0.0, 1.0, len(cat))[:, None] * 0.8
    own = rng.normal(0.0, 0.6, (len(cat), 3))
    return mean * np.exp(sd[:, None] * (common + own))


def choose(rng: np.random.Generator, names: list[str], p: list[float], n: int) -> np.ndarray:
    return np.array([CAT[x] for x in names])[rng.choice(len(names), size=n, p=p)]


def add_path(
    agents: Agents,
    rng: np.random.Generator,
    scene: int,
    cat: np.ndarray,
    p0: np.ndarray,
    h0: np.ndarray,
    s_turn: np.ndarray,
    phi: np.ndarray,
    radius: np.ndarray,
    cruise: np.ndarray,
    duration: float,
    kind: int,
    stop_p: float,
    size: np.ndarray | None = None,
    speed: dict[str, np.ndarray] | None = None,
    parent: np.ndarray | None = None,
) -> dict[str, np.ndarray]:
    """Append path agents; returns their speed schedule (so trailers can copy it).

    ``parent`` (global agent indices, -1 for none) marks trailers, which move at their tractor's
    speed instead of following traffic.
    """
    n = len(cat)
    if speed is None:
        stop = rng.random(n) < stop_p
        speed = {
            "v_c1": cruise,
            "v_c2": cruise * rng.uniform(0.6, 1.3, n),
            "t_change": rng.uniform(0.0, duration * 1.5, n),
            "t_stop": np.where(stop, rng.uniform(1.0, max(duration - 3.0, 1.5), n), 1e9),
            "d_stop": rng.uniform(3.0, 9.0, n),
            "v0": cruise * rng.uniform(0.7, 1.1, n),
        }
    size = draw_sizes(rng, cat) if size is None else size
    agents.add(
        scene=np.full(n, scene),
        cat=cat,
        size=size,
        p0=p0,
        h0=h0,
        s_turn=s_turn,
        phi=phi,
        radius=radius,
        kind=np.full(n, kind),
        parent=np.full(n, -1) if parent is None else parent,
        **speed,
    )
    return speed


def draw_turns(rng: np.random.Generator, n: int, p_turn: float) -> tuple[np.ndarray, np.ndarray]:
    """Turn angle (rad, + left) and radius (m) of ``n`` agents."""
    u = rng.random(n)
    phi = np.where(u < p_turn / 2, -np.pi / 2, np.where(u < p_turn, np.pi / 2, 0.0))
    radius = np.where(phi < 0, rng.uniform(7.0, 10.0, n), rng.uniform(11.0, 15.0, n))
    return phi, radius


def main_road_s_turn(
    x0: np.ndarray, heading_pos: np.ndarray, cross: np.ndarray, radius: np.ndarray
) -> np.ndarray:
    """Arc length to the start of the turn at the next cross road ahead (inf when none)."""
    ahead = np.where(heading_pos[:, None], cross[None] - x0[:, None], x0[:, None] - cross[None])
    ahead = np.where(ahead > radius[:, None] + 3.0, ahead, np.inf)
    return ahead.min(axis=1) - 0.8 * radius
