"""Roads and driving scenarios: a seeded random route as profiles over distance.

A :class:`Route` holds, every ``ds`` metres along the road, its curvature (left
positive), grade angle (uphill positive), the speed a driver aims for before
curves (speed limit, traffic) and the lateral offset of the lane the driver wants
to be in (lane changes), plus the stops (red lights, stop signs) with their
waiting times.  :data:`SCENARIOS` are the presets; a scenario is one or more
:class:`RoadType` segments.

Examples
--------
>>> import numpy as np
>>> route = build_route(SCENARIOS["urban"], 2000.0, seed=1)
>>> route.length >= 2000.0
True
>>> bool(np.all(route.speed_limit <= 50 / 3.6 + 1e-9))
True
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

KMH = 1 / 3.6
LANE_WIDTH = 3.5  #: m


@dataclass(frozen=True)
class RoadType:
    """Statistics of one kind of road; :func:`build_route` draws blocks from them."""

    name: str
    speed_limits_kmh: tuple[float, ...]  #: a zone's limit is drawn from these
    zone_m: tuple[float, float]  #: length of a speed-limit zone
    block_m: tuple[float, float]  #: straight (or gently winding) stretch between events
    wiggle_radius_m: float  #: smallest radius of the gentle road meander (0: straight blocks)
    p_bend: float  #: probability that a block ends in a bend
    bend_radius_m: tuple[float, float]
    bend_angle_deg: tuple[float, float]
    p_turn: float  #: ... in a 90 degree turn at an intersection
    turn_radius_m: tuple[float, float]
    p_light: float  #: ... at a traffic light
    p_red: float  #: chance that a light is red
    red_s: tuple[float, float]  #: waiting time at a red light
    p_stop_sign: float  #: ... at a stop sign (waiting 1-3 s)
    p_slowdown: float  #: chance per block of traffic ahead (slow stretch)
    slowdown_factor: tuple[float, float]
    lanes: int
    lane_changes_per_km: float
    grade_max: float  #: largest grade (rise / run)
    transition_m: float  #: length over which curvature builds up (clothoid-like)
    hill_m: tuple[float, float]  #: wavelengths of the hills


URBAN = RoadType(
    "urban", (30, 40, 50, 50), (300, 900), (60, 220), 0.0, 0.15, (25, 60), (20, 60),
    0.3, (7, 14), 0.35, 0.55, (5, 35), 0.1, 0.12, (0.3, 0.7), 1, 0.0, 0.03, 6.0, (150, 900),
)
SUBURBAN = RoadType(
    "suburban", (50, 60, 70), (600, 2000), (150, 500), 250.0, 0.45, (60, 300), (20, 90),
    0.08, (10, 18), 0.12, 0.5, (5, 30), 0.05, 0.08, (0.5, 0.8), 1, 0.0, 0.05, 20.0, (250, 1500),
)
HIGHWAY = RoadType(
    "highway", (100, 110, 120, 130), (2000, 6000), (500, 1500), 1500.0, 0.4, (500, 2500), (5, 40),
    0.0, (0, 0), 0.0, 0.0, (0, 0), 0.0, 0.06, (0.6, 0.85), 3, 0.6, 0.035, 80.0, (800, 5000),
)
ROAD_TYPES = {r.name: r for r in (URBAN, SUBURBAN, HIGHWAY)}


@dataclass(frozen=True)
class Scenario:
    """A driving preset: which roads, how long each segment, the speed at t = 0."""

    name: str
    description: str
    roads: tuple[RoadType, ...]
    segment_s: tuple[float, float] = (float("inf"), float("inf"))  #: seconds of driving per segment
    start_speed_kmh: tuple[float, float] = (0.0, 0.0)  #: drawn uniformly; 0 starts at rest


SCENARIOS: dict[str, Scenario] = {
    s.name: s
    for s in (
        Scenario("urban", "city streets, 30-50 km/h, traffic lights, stop signs, turns", (URBAN,)),
        Scenario("suburban", "arterial roads, 50-70 km/h, curves, occasional lights", (SUBURBAN,)),
        Scenario("highway", "motorway, 100-130 km/h, lane changes, traffic slow-downs", (HIGHWAY,),
                 start_speed_kmh=(60.0, 90.0)),
        Scenario("mixed", "segments of urban, suburban and highway driving", (URBAN, SUBURBAN, HIGHWAY),
                 segment_s=(35.0, 100.0)),
    )
}


@dataclass(frozen=True)
class Route:
    """Road profiles sampled every ``ds`` metres, and the stops along the road."""

    ds: float
    curvature: np.ndarray  #: 1/m, left positive
    grade: np.ndarray  #: rad, uphill positive
    speed_limit: np.ndarray  #: m/s, what a driver aims for on a straight (limit or traffic)
    lane_offset: np.ndarray  #: m, lateral position the driver wants (lane changes), left positive
    road: np.ndarray  #: int8 index into ``roads``
    roads: tuple[str, ...]
    stop_at: np.ndarray  #: m, positions of stop lines where the driver must stop
    stop_wait: np.ndarray  #: s, how long the driver waits there

    @property
    def length(self) -> float:
        return self.ds * (len(self.curvature) - 1)

    def packed(self) -> np.ndarray:
        """``float64[2, n]``: curvature and grade rows, as the plant kernel reads them."""
        return np.ascontiguousarray(np.vstack([self.curvature, self.grade]), dtype=np.float64)


def straight_route(length: float = 10000.0, grade: float = 0.0, ds: float = 1.0) -> Route:
    """A straight road of constant grade angle (rad) with no stops, for open-loop tests.

    >>> straight_route(100.0).length
    100.0
    """
    n = int(round(length / ds)) + 1
    z = np.zeros(n)
    return Route(ds, z, np.full(n, grade), np.full(n, 30.0), z.copy(), np.zeros(n, np.int8), ("test",),
                 np.zeros(0), np.zeros(0))


def _segment(road: RoadType, length: float, rng: np.random.Generator, ds: float):
    """Profiles of one road segment of about ``length`` metres."""
    kappa, limit, stops = [], [], []
    pos, zone_end, zone_limit = 0.0, 0.0, 0.0
    while pos < length:
        if pos >= zone_end:
            zone_limit = rng.choice(road.speed_limits_kmh) * KMH
            zone_end = pos + rng.uniform(*road.zone_m)
        n = int(rng.uniform(*road.block_m) / ds)
        block = np.zeros(n)
        if road.wiggle_radius_m > 0:  # gentle meander: a few smooth sinusoidal bends
            wave = rng.uniform(300, 1200) if road.name == "suburban" else rng.uniform(800, 3000)
            amp = rng.uniform(0.2, 1.0) / road.wiggle_radius_m
            block = amp * np.sin(2 * np.pi * np.arange(n) * ds / wave + rng.uniform(0, 2 * np.pi))
        lim = np.full(n, zone_limit)
        if rng.random() < road.p_slowdown:  # traffic ahead: a slow stretch
            a = rng.integers(0, n)
            b = min(n, a + int(rng.uniform(60, 400) / ds))
            lim[a:b] *= rng.uniform(*road.slowdown_factor)
        kappa.append(block)
        limit.append(lim)
        pos += n * ds
        u = rng.random()
        edges = np.cumsum([road.p_bend, road.p_turn, road.p_light, road.p_stop_sign])
        if u < edges[0] or u < edges[1]:
            turn = u >= edges[0]
            radius = rng.uniform(*(road.turn_radius_m if turn else road.bend_radius_m))
            angle = np.pi / 2 if turn else np.radians(rng.uniform(*road.bend_angle_deg))
            m = max(1, int(radius * angle / ds))
            kappa.append(np.full(m, rng.choice([-1.0, 1.0]) / radius))
            limit.append(np.full(m, zone_limit))
            pos += m * ds
        elif u < edges[2]:
            if rng.random() < road.p_red:
                stops.append((pos, rng.uniform(*road.red_s)))
        elif u < edges[3]:
            stops.append((pos, rng.uniform(1.0, 3.0)))
    kappa = np.concatenate(kappa)
    width = max(1, int(road.transition_m / ds))
    kappa = np.convolve(kappa, np.ones(width) / width, mode="same")
    return kappa, np.concatenate(limit), stops


def _lane_offsets(road: RoadType, limit: np.ndarray, rng: np.random.Generator, ds: float, lane: int,
                  exit_after: bool) -> tuple[np.ndarray, int]:
    """Target lateral offset (lane changes, cosine-shaped over 4-7 s of driving) and the final lane.

    Starts in ``lane``; with ``exit_after`` it is back in the first lane (0) by the end.
    """
    n = len(limit)
    offset = np.full(n, LANE_WIDTH * lane)
    if road.lanes < 2 or road.lane_changes_per_km <= 0:
        return np.zeros(n), 0
    pos = 0
    while True:
        pos += int(rng.exponential(1000.0 / road.lane_changes_per_km) / ds)
        if pos >= n:
            break
        new = lane + (1 if lane == 0 else -1 if lane == road.lanes - 1 else rng.choice([-1, 1]))
        span = max(2, int(limit[pos] * rng.uniform(4.0, 7.0) / ds))
        end = pos + span
        if end >= n:  # no lane change across the segment's end
            break
        shape = 0.5 - 0.5 * np.cos(np.pi * np.arange(end - pos) / span)
        offset[pos:end] = LANE_WIDTH * (lane + (new - lane) * shape)
        offset[end:] = LANE_WIDTH * new
        lane, pos = int(new), end
    if exit_after and lane != 0:  # back to the first lane before the road ends
        span = max(2, int(limit[-1] * 6.0 / ds))
        a = max(0, n - span - int(100 / ds))
        b = min(n, a + span)
        offset[a:b] = offset[a] * (0.5 + 0.5 * np.cos(np.pi * np.arange(b - a) / span))
        offset[b:] = 0.0
        lane = 0
    return offset, lane


def _grade_profile(road_idx: np.ndarray, roads: tuple[RoadType, ...], rng: np.random.Generator,
                   ds: float) -> np.ndarray:
    """Smooth hills: per road type a sum of sinusoids over distance, scaled to its steepest grade.

    Road types blend over 100 m where one segment meets the next.
    """
    n = len(road_idx)
    s = np.arange(n) * ds
    grade = np.zeros(n)
    for i, road in enumerate(roads):
        waves = rng.uniform(*road.hill_m, size=4)
        weights = rng.uniform(0.3, 1.0, size=4)
        phases = rng.uniform(0, 2 * np.pi, size=4)
        g = sum(w * np.sin(2 * np.pi * s / lam + ph) for lam, w, ph in zip(waves, weights, phases)) / 2.6
        share = np.convolve(np.pad((road_idx == i).astype(float), 50, mode="edge"), np.ones(101) / 101, mode="valid")
        grade += share * np.clip(g, -1.0, 1.0) * road.grade_max
    return np.arctan(grade)


def _child(seed: np.random.SeedSequence, *key: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence(seed.entropy, spawn_key=tuple(seed.spawn_key) + key))


def build_route(scenario: Scenario, length: float, seed: int | np.random.SeedSequence = 0, ds: float = 1.0) -> Route:
    """Draw a route at least ``length`` metres long for ``scenario``.

    The route is a chain of segments, each drawn from its own generator, so a
    longer route starts with the same road as a shorter one of the same seed.
    Multi-road scenarios alternate their roads (each appears before any repeats;
    segment lengths from ``segment_s`` at each road's typical speed); a single-road
    scenario chains segments of about five minutes of driving.
    """
    seed = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
    roads = scenario.roads
    order_rng, seg_rng = _child(seed, 0), _child(seed, 1)
    order: list[int] = []

    def next_road(previous: int | None) -> int:
        while not order:
            order.extend(int(i) for i in order_rng.permutation(len(roads))
                         if len(roads) == 1 or previous is None or i != previous)
        return order.pop(0)

    parts, total, lane = [], 0.0, 0
    current = next_road(None)
    while total < length:
        road = roads[current]
        rng = _child(seed, 2, len(parts))
        finite = np.isfinite(scenario.segment_s[0])
        seconds = seg_rng.uniform(*scenario.segment_s) if finite else 300.0
        typical = 0.75 * np.mean(road.speed_limits_kmh) * KMH
        kappa, limit, stops = _segment(road, max(200.0, seconds * typical), rng, ds)
        upcoming = next_road(current)
        offset, lane = _lane_offsets(road, limit, rng, ds, lane, exit_after=upcoming != current)
        parts.append((current, kappa, limit, offset, [(total + a, w) for a, w in stops]))
        total += len(kappa) * ds
        current = upcoming
    kappa = np.concatenate([p[1] for p in parts])
    limit = np.concatenate([p[2] for p in parts])
    offset = np.concatenate([p[3] for p in parts])
    road_idx = np.concatenate([np.full(len(p[1]), p[0], dtype=np.int8) for p in parts])
    stops = [s for p in parts for s in p[4] if s[0] > 30.0]  # no stop line right at the start
    return Route(
        ds=ds, curvature=kappa, grade=_grade_profile(road_idx, roads, _child(seed, 3), ds), speed_limit=limit,
        lane_offset=offset, road=road_idx, roads=tuple(r.name for r in roads),
        stop_at=np.array([s[0] for s in stops]), stop_wait=np.array([s[1] for s in stops]),
    )
