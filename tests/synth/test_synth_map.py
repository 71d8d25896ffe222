"""HD-map structure of the generated cities (in memory, no rendering) and the ray caster's maths."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from topomask.synth import make_config
from topomask.synth.city import build_city
from topomask.synth.lanes import CORNER_TURN_DEG, junction_flags
from topomask.synth.raycast import trace_ground
from topomask.synth.terrain import make_terrain

AV2_MARKS = {
    "NONE", "UNKNOWN", "SOLID_WHITE", "DASHED_WHITE", "SOLID_YELLOW", "DASHED_YELLOW", "DOUBLE_SOLID_WHITE",
    "DOUBLE_SOLID_YELLOW", "DOUBLE_DASH_WHITE", "DOUBLE_DASH_YELLOW", "DASH_SOLID_WHITE", "DASH_SOLID_YELLOW",
    "SOLID_DASH_WHITE", "SOLID_DASH_YELLOW", "SOLID_BLUE",
}


@pytest.fixture(scope="module")
def cities():
    cfg = make_config("default", seed=0)
    return [build_city(cfg, i) for i in range(cfg.n_cities)]


def test_lane_graph_is_connected_and_continuous(cities) -> None:
    for city in cities:
        lanes = city.cmap.lanes
        for lane in lanes.values():
            assert lane.successors and lane.predecessors  # a closed city network: no dead ends
            assert lane.left_mark in AV2_MARKS and lane.right_mark in AV2_MARKS
            for s in lane.successors:
                nxt = lanes[s]
                assert lane.id in nxt.predecessors
                np.testing.assert_allclose(lane.left[-1], nxt.left[0], atol=1e-6)
                np.testing.assert_allclose(lane.right[-1], nxt.right[0], atol=1e-6)
            for nb, back in ((lane.right_neighbor, "left_neighbor"), (lane.left_neighbor, None)):
                if nb is not None and back is not None:
                    assert getattr(lanes[nb], back) == lane.id


def test_lane_widths_follow_the_city_style(cities) -> None:
    for city in cities:
        w = city.style.lane_width_m
        for lane in city.cmap.lanes.values():
            if not lane.connector and lane.right_mark != "NONE":  # street lanes (the pocket taper excluded)
                width = np.linalg.norm(lane.left[:, :2] - lane.right[:, :2], axis=1)
                np.testing.assert_allclose(width, w, rtol=1e-6)


def test_cities_differ_in_layout_and_junction_types(cities) -> None:
    kinds = set()
    lanes_per_dir = set()
    for city in cities:
        net = city.network
        degree = np.array([len(net.incident(i)) for i in range(len(net.nodes))])
        kinds |= set(degree.tolist())
        lanes_per_dir |= {s.lanes for s in net.streets}
        connectors = [ln for ln in city.cmap.lanes.values() if ln.is_intersection]
        assert len(connectors) > 20
    assert {3, 4} <= kinds  # T-junctions and 4-way crossings
    assert lanes_per_dir == {1, 2, 3}
    styles = {c.style.layout for c in cities}
    assert styles == {"grid", "organic"}
    assert len({round(c.style.lane_width_m, 2) for c in cities}) == len(cities)


def test_turn_pockets_split_and_intersections_merge(cities) -> None:
    splits = merges = 0
    for city in cities:
        lanes = city.cmap.lanes
        for lane in lanes.values():
            street_succ = [s for s in lane.successors if not lanes[s].is_intersection]
            if not lane.is_intersection and len(street_succ) == 2:
                splits += 1  # a lane that forks into a through lane and a pocket
            if not lane.is_intersection and sum(lanes[p].is_intersection for p in lane.predecessors) >= 3:
                merges += 1
    assert splits > 10 and merges > 10


def test_corners_are_junctions_and_bends_have_real_radii(cities) -> None:
    """L-corners are intersections (the GT stops merging there, as on AV2 maps); a plain bend turns
    at most ``CORNER_TURN_DEG`` with every lane's mean radius above 15 m (``BEND_INNER_RADIUS_M`` is 20 m)."""
    corners = bends = 0
    for city in cities:
        degree = np.array([len(city.network.incident(i)) for i in range(len(city.network.nodes))])
        flags = junction_flags(city.network)
        assert flags[degree >= 3].all()
        corners += int((flags & (degree == 2)).sum())
        assert len(city.cmap.junction_nodes) == int(flags.sum())
        for lane in city.cmap.lanes.values():
            if not lane.connector or lane.is_intersection:
                continue
            step = np.diff(city.graph.centres[lane.id][:, :2], axis=0)
            heading = np.unwrap(np.arctan2(step[:, 1], step[:, 0]))
            turn = abs(heading[-1] - heading[0])
            bends += turn > np.radians(5.0)
            assert turn <= np.radians(CORNER_TURN_DEG + 1.0)
            if turn > np.radians(5.0):
                assert np.linalg.norm(step, axis=1).sum() / turn > 15.0  # AV2: p5 23 m, smallest 11 m
    assert corners >= 6 and bends >= 4


def test_terrain_gives_real_grades_and_relief(cities) -> None:
    hilly = [c for c in cities if c.style.max_grade >= 0.06]
    assert hilly
    for city in cities:
        for lane in list(city.cmap.lanes.values())[:400]:
            d = np.diff(lane.left, axis=0)
            run = np.linalg.norm(d[:, :2], axis=1)
            assert np.all(np.abs(d[:, 2]) <= city.style.max_grade * run + 1e-6)
    for city in hilly:
        z = np.concatenate([ln.left[:, 2] for ln in city.cmap.lanes.values()])
        assert z.max() - z.min() > 5.0
        grades = [np.abs(np.diff(ln.left[:, 2])) / np.maximum(np.linalg.norm(np.diff(ln.left[:, :2], axis=0),
                                                                              axis=1), 1e-6)
                  for ln in city.cmap.lanes.values()]
        assert np.max(np.concatenate(grades)) > 0.05


def test_crossings_and_drivable_areas_exist(cities) -> None:
    for city in cities:
        assert len(city.cmap.drivable_areas) > 20
        for e1, e2 in city.cmap.crossings.values():
            assert e1.shape == (2, 3) and e2.shape == (2, 3)
            assert 2.5 < np.linalg.norm(e1[0, :2] - e2[0, :2]) < 3.5
    assert sum(len(c.cmap.crossings) for c in cities) > 50


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 1000),
    grade=st.floats(0.005, 0.1),
    x=st.floats(-500, 500),
    y=st.floats(-500, 500),
    az=st.floats(-np.pi, np.pi),
    el=st.floats(-1.5, -0.03),
    gridded=st.booleans(),
)
def test_sphere_tracing_lands_on_the_terrain(seed, grade, x, y, az, el, gridded) -> None:
    """The hit lies on the analytic terrain (within 1 cm) and the ray stays above ground before it,
    both with the analytic height and with the 2 m height grid the renderer uses."""
    t = make_terrain(np.random.default_rng(seed), grade, 250.0)
    gx, gy = t.gradient(np.array([x]), np.array([y]))
    assert np.hypot(gx, gy)[0] <= t.lipschitz + 1e-12
    if gridded:
        xs, ys = x - 320 + 2.0 * np.arange(321), y - 320 + 2.0 * np.arange(321)
        hgrid, hmeta = t.height(xs[None, :], ys[:, None]), np.array([x - 320, y - 320, 2.0])
    else:
        hgrid, hmeta = np.zeros((1, 1)), np.array([0.0, 0.0, 1.0])  # empty grid: analytic everywhere
    oz = float(t.height(x, y)) + 1.6
    d = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    tmax = 300.0
    hit = trace_ground(t.waves, t.base_m, t.lipschitz, hgrid, hmeta, x, y, oz, d[0], d[1], d[2], tmax)
    if hit < 0:
        assert abs(el) < 0.2  # only shallow rays may miss within range
        return
    p = np.array([x, y, oz]) + hit * d
    assert abs(p[2] - float(t.height(p[0], p[1]))) < 0.01
    ts = np.linspace(0.0, hit * 0.999, 200)
    above = oz + ts * d[2] - t.height(x + ts * d[0], y + ts * d[1])
    assert np.all(above > -0.01)


def test_drives_revisit_places_under_other_visits(cities) -> None:
    """Geographic overlap, as in AV2: many drives start where another started, at another time of day."""
    from topomask.synth.world import plan_logs

    cfg = make_config("default", seed=0)
    plans = [p for c in cities for p in plan_logs(cfg, c)]
    by_place: dict[tuple[int, int], list] = {}
    for p in plans:
        by_place.setdefault((p.city, p.lanes[0]), []).append(p)
    shared = [group for group in by_place.values() if len(group) > 1]
    assert sum(len(g) for g in shared) >= 0.3 * len(plans)
    for group in shared:
        assert len({(p.visit.time_of_day, round(p.visit.sun_azimuth_deg, 3)) for p in group}) == len(group)
        assert len({p.lanes for p in group}) > 1 or len(group) == 1  # routes diverge after the start
