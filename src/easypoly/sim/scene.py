"""One scene's agents of the synthetic world: road layout, vehicles, pedestrians, static objects."""

from __future__ import annotations

import numpy as np

from easypoly.sim.agents import (
    Agents,
    add_path,
    choose,
    draw_sizes,
    draw_turns,
    main_road_s_turn,
)
from easypoly.sim.truth import (
    BIKE_LANE,
    CAT,
    KIND_CYCLE,
    KIND_EGO,
    KIND_PARKED,
    KIND_PARKED_CYCLE,
    KIND_PED,
    KIND_STATIC,
    KIND_VEHICLE,
    LANES,
    PARKING,
    RACK_Y,
    SIDEWALK,
)


def scene_agents(
    rng: np.random.Generator,
    scene: int,
    duration: float,
    density: float,
    vehicles: Agents,
    peds: Agents,
    static: Agents,
) -> None:
    """Draw every agent of one scene in its local road frame."""
    extent = 12.0 * duration + 160.0
    cross = np.cumsum(rng.uniform(80.0, 140.0, 8)) - rng.uniform(60.0, 120.0)
    cross = cross[cross < extent]
    pois = lambda mean: int(rng.poisson(mean * density))  # noqa: E731

    # Ego: lane y = -1.75, heading +x, may turn at the first cross road ahead, may stop.
    phi, radius = draw_turns(rng, 1, 0.3)
    x0 = np.zeros(1)
    s_turn = main_road_s_turn(x0, np.ones(1, bool), cross, radius)
    add_path(
        vehicles,
        rng,
        scene,
        np.array([CAT["vehicle.car"]]),
        np.array([[0.0, -1.75]]),
        np.zeros(1),
        s_turn,
        phi,
        radius,
        rng.uniform(6.0, 11.0, 1),
        duration,
        KIND_EGO,
        0.35,
    )

    # Main-road traffic (cars, trucks with trailers, buses, motorcycles).
    n = pois(24.0)
    cat = choose(
        rng,
        [
            "vehicle.car",
            "vehicle.truck",
            "vehicle.bus.rigid",
            "vehicle.bus.bendy",
            "vehicle.motorcycle",
        ],
        [0.76, 0.11, 0.05, 0.01, 0.07],
        n,
    )
    lane = np.array(LANES)[rng.integers(0, 4, n)]
    x0 = rng.uniform(-150.0, extent, n)
    x0 = np.where((lane == -1.75) & (np.abs(x0) < 15.0), x0 + 40.0, x0)
    heading_pos = lane < 0
    phi, radius = draw_turns(rng, n, 0.3)
    s_turn = main_road_s_turn(x0, heading_pos, cross, radius)
    cruise = np.where(
        np.isin(cat, [CAT["vehicle.bus.rigid"], CAT["vehicle.bus.bendy"]]),
        rng.uniform(5.0, 9.0, n),
        rng.uniform(6.0, 13.0, n),
    )
    p0 = np.stack([x0, lane], axis=1)
    h0 = np.where(heading_pos, 0.0, np.pi)
    size = draw_sizes(rng, cat)
    first = len(vehicles)
    speed = add_path(
        vehicles,
        rng,
        scene,
        cat,
        p0,
        h0,
        s_turn,
        phi,
        radius,
        cruise,
        duration,
        KIND_VEHICLE,
        0.3,
        size=size,
    )
    # Trailers behind some trucks: same path and speed, shifted back along it.
    towing = (cat == CAT["vehicle.truck"]) & (rng.random(n) < 0.35)
    if towing.any():
        k = int(towing.sum())
        tcat = np.full(k, CAT["vehicle.trailer"])
        tsize = draw_sizes(rng, tcat)
        back = size[towing, 1] / 2 + 1.2 + tsize[:, 1] / 2
        d0 = np.stack([np.cos(h0[towing]), np.sin(h0[towing])], axis=1)
        add_path(
            vehicles,
            rng,
            scene,
            tcat,
            p0[towing] - back[:, None] * d0,
            h0[towing],
            s_turn[towing] + back,
            phi[towing],
            radius[towing],
            cruise[towing],
            duration,
            KIND_VEHICLE,
            0.0,
            size=tsize,
            speed={k_: v[towing] for k_, v in speed.items()},
            parent=first + np.flatnonzero(towing),
        )

    # Cross-road traffic.
    n = pois(8.0)
    if len(cross) and n:
        cat = choose(
            rng, ["vehicle.car", "vehicle.truck", "vehicle.motorcycle"], [0.85, 0.1, 0.05], n
        )
        road = cross[rng.integers(0, len(cross), n)]
        lane = np.array(LANES)[rng.integers(0, 4, n)]
        y0 = rng.uniform(-150.0, 150.0, n)
        going_up = lane < 0  # heading +y on the right-hand lanes
        h0 = np.where(going_up, np.pi / 2, -np.pi / 2)
        phi, radius = draw_turns(rng, n, 0.3)
        toward = np.where(going_up, -y0, y0)
        s_turn = np.where(toward > radius + 3.0, toward - 0.8 * radius, np.inf)
        p0 = np.stack([road - lane, y0], axis=1)
        add_path(
            vehicles,
            rng,
            scene,
            cat,
            p0,
            h0,
            s_turn,
            phi,
            radius,
            rng.uniform(6.0, 12.0, n),
            duration,
            KIND_VEHICLE,
            0.4,
        )

    # Cyclists on the bike lanes (rarely turning).
    n = pois(2.5)
    if n:
        side = rng.choice([-1.0, 1.0], n)
        x0 = rng.uniform(-60.0, extent, n)
        phi, radius = draw_turns(rng, n, 0.1)
        s_turn = main_road_s_turn(x0, side < 0, cross, radius)
        cat = choose(rng, ["vehicle.bicycle", "vehicle.motorcycle"], [0.85, 0.15], n)
        add_path(
            vehicles,
            rng,
            scene,
            cat,
            np.stack([x0, side * BIKE_LANE], axis=1),
            np.where(side < 0, 0.0, np.pi),
            s_turn,
            phi,
            radius,
            rng.uniform(2.5, 6.0, n),
            duration,
            KIND_CYCLE,
            0.2,
        )

    # Pedestrians: walkers, crossers, groups; birth and death windows for some.
    def walkers(n: int, y: np.ndarray, h0: np.ndarray, x0: np.ndarray, crossing: bool) -> None:
        cat = choose(rng, ["human.pedestrian.adult", "human.pedestrian.child"], [0.88, 0.12], n)
        v = rng.uniform(0.8, 1.8, n)
        k_turn = 3
        t_turn = np.sort(rng.uniform(0.0, duration, (n, k_turn)), axis=1)
        d_turn = rng.uniform(1.0, 2.5, (n, k_turn))
        dh = rng.choice([-1.0, 1.0], (n, k_turn)) * rng.uniform(0.3, 2.0, (n, k_turn))
        dh *= rng.random((n, k_turn)) < 0.35
        if crossing:  # cross the road, then turn onto the sidewalk
            t_turn[:, 0] = 2 * SIDEWALK[0] / v
            dh[:, 0] = rng.choice([-1.0, 1.0], n) * np.pi / 2
        stop = rng.random((n, 2)) < 0.3
        t_stop = np.where(stop, rng.uniform(0.0, duration, (n, 2)), 1e9)
        birth = np.where(rng.random(n) < 0.15, rng.uniform(0.0, duration * 0.7, n), -1.0)
        death = np.where(rng.random(n) < 0.15, rng.uniform(duration * 0.3, duration, n), 1e9)
        peds.add(
            scene=np.full(n, scene),
            cat=cat,
            size=draw_sizes(rng, cat),
            p0=np.stack([x0, y], axis=1),
            h0=h0,
            v=v,
            t_turn=t_turn,
            d_turn=d_turn,
            dh=dh,
            t_stop=t_stop,
            d_stop=rng.uniform(2.0, 8.0, (n, 2)),
            birth=birth,
            death=death,
            group=np.full(n, -1),
            offset=np.zeros((n, 2)),
        )

    n = pois(16.0)
    if n:
        side = rng.choice([-1.0, 1.0], n)
        walkers(
            n,
            side * rng.uniform(*SIDEWALK, n),
            rng.choice([0.0, np.pi], n) + rng.normal(0, 0.05, n),
            rng.uniform(-80.0, extent - 60.0, n),
            False,
        )
    n = pois(2.0)
    if n:
        side = rng.choice([-1.0, 1.0], n)
        x0 = rng.uniform(-40.0, extent - 60.0, n)
        walkers(n, side * SIDEWALK[0], np.where(side > 0, -np.pi / 2, np.pi / 2), x0, True)
    n = pois(7.0)
    for _ in range(n):  # groups: a leader and 1-3 followers at fixed offsets
        side = rng.choice([-1.0, 1.0])
        leader = len(peds)
        walkers(
            1,
            np.array([side * rng.uniform(*SIDEWALK)]),
            np.array([rng.choice([0.0, np.pi])]),
            np.array([rng.uniform(-80.0, extent - 60.0)]),
            False,
        )
        m = int(rng.integers(1, 4))
        cat = choose(rng, ["human.pedestrian.adult", "human.pedestrian.child"], [0.75, 0.25], m)
        offset = np.stack([rng.uniform(-1.5, 1.5, m), rng.uniform(-1.2, 1.2, m)], axis=1)
        offset[np.abs(offset).max(axis=1) < 0.7, 1] += 0.9
        peds.add(
            scene=np.full(m, scene),
            cat=cat,
            size=draw_sizes(rng, cat),
            p0=np.zeros((m, 2)),
            h0=np.zeros(m),
            v=np.zeros(m),
            t_turn=np.zeros((m, 3)),
            d_turn=np.ones((m, 3)),
            dh=np.zeros((m, 3)),
            t_stop=np.full((m, 2), 1e9),
            d_stop=np.ones((m, 2)),
            birth=np.full(m, -1.0),
            death=np.full(m, 1e9),
            group=np.full(m, leader),
            offset=offset,
        )

    # Static objects: standing pedestrians, parked vehicles, racks with bicycles, barriers, cones.
    def place(
        cat: np.ndarray,
        xy: np.ndarray,
        yaw: np.ndarray,
        kind: int,
        size: np.ndarray | None = None,
        rack: bool = False,
    ) -> None:
        n = len(cat)
        static.add(
            scene=np.full(n, scene),
            cat=cat,
            size=draw_sizes(rng, cat) if size is None else size,
            xy=xy,
            yaw=yaw,
            kind=np.full(n, kind),
            rack=np.full(n, rack),
        )

    n = pois(4.0)
    if n:
        side = rng.choice([-1.0, 1.0], n)
        place(
            choose(rng, ["human.pedestrian.adult", "human.pedestrian.child"], [0.85, 0.15], n),
            np.stack([rng.uniform(-80.0, extent - 60.0, n), side * rng.uniform(*SIDEWALK, n)], 1),
            rng.uniform(-np.pi, np.pi, n),
            KIND_PED,
        )
    for side in (-1.0, 1.0):
        n = pois(12.0)
        if not n:
            continue
        cat = choose(
            rng,
            ["vehicle.car", "vehicle.truck", "vehicle.trailer", "vehicle.motorcycle"],
            [0.85, 0.07, 0.04, 0.04],
            n,
        )
        size = draw_sizes(rng, cat)
        x = -120.0 + np.cumsum(size[:, 1] + rng.exponential(12.0, n) + 0.8)
        yaw = (0.0 if side < 0 else np.pi) + rng.normal(0.0, 0.04, n)
        moto = cat == CAT["vehicle.motorcycle"]
        for sel, kind in ((~moto, KIND_PARKED), (moto, KIND_PARKED_CYCLE)):
            if sel.any():
                place(
                    cat[sel],
                    np.stack(
                        [
                            x[sel],
                            np.full(sel.sum(), side * PARKING) + rng.normal(0, 0.15, sel.sum()),
                        ],
                        1,
                    ),
                    yaw[sel],
                    kind,
                    size[sel],
                )
    for _ in range(pois(0.8)):
        m = int(rng.integers(2, 7))
        side = rng.choice([-1.0, 1.0])
        length = 0.75 * m + 0.6
        rx = rng.uniform(-40.0, extent - 60.0)
        place(
            np.array([CAT["static_object.bicycle_rack"]]),
            np.array([[rx, side * RACK_Y]]),
            np.zeros(1),
            KIND_STATIC,
            np.array([[2.2, length, 1.2]]),
        )
        bx = rx - length / 2 + 0.6 + 0.75 * np.arange(m)
        place(
            np.full(m, CAT["vehicle.bicycle"]),
            np.stack([bx, np.full(m, side * RACK_Y)], 1),
            np.full(m, np.pi / 2) + rng.normal(0, 0.05, m),
            KIND_PARKED_CYCLE,
            rack=True,
        )
    for name, spacing, mean in (
        ("movable_object.barrier", 2.6, 1.0),
        ("movable_object.trafficcone", 2.0, 1.0),
    ):
        for _ in range(pois(mean)):
            m = int(rng.integers(3, 9))
            side = rng.choice([-1.0, 1.0])
            x = rng.uniform(-40.0, extent - 60.0) + spacing * np.arange(m)
            y = side * (6.9 if name.endswith("barrier") else rng.uniform(3.0, 6.5))
            place(
                np.full(m, CAT[name]),
                np.stack([x, np.full(m, y)], 1),
                np.full(m, np.pi / 2) + rng.normal(0, 0.03, m),
                KIND_STATIC,
            )
