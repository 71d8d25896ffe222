"""Traffic lights and road signs at junction approaches, their colour cycle and their box objects.

Only built when ``WorldConfig.traffic_elements`` is on, from the city's own random stream
``default_rng([seed, STREAM_TRAFFIC, city])``, which no other component draws from (a lane-only
world is byte-identical to one generated before this module existed).

Approaches are read back from the city's lane graph: a junction's connector lanes
(``is_intersection``) start at the end of the approach lanes that feed them; approach lanes that end
at the same junction with the same heading (within ``APPROACH_HEADING_TOL_DEG``) form one approach.
Every connector's turn (its end heading against the approach's) is a movement: straight
(``|turn| < SLIGHT_TURN_DEG``), slight left / right (up to ``TURN_DEG``), left / right beyond.
Only junctions with >= 3 approaches carry traffic elements (L-corners carry none).

* A share ``SIGNAL_SHARE`` of them is signalised: every approach gets one light, its housing hanging
  from a mast arm over the middle of the approach at the stop line (the lane ends), facing the
  approaching traffic. Its colour (OpenLane-V2 attributes 1 red, 2 green, 3 yellow) is a function of the
  keyframe timestamp: the junction's approaches are split into two phase groups by axis (within 45
  degrees of the first approach's axis, or not); group A is green for ``green_s`` (6-12 s, drawn per
  junction), yellow for ``YELLOW_S``, then red while group B runs the same half cycle shifted by half a
  cycle (an all-red ``ALL_RED_S`` closes each half), from a per-junction offset.
* Each approach (signalised or not) gets a road sign with probability ``SIGN_SHARE``, standing at the
  right roadside ``SIGN_SETBACK_M`` before the stop line, its attribute drawn uniformly from those
  consistent with the approach's movements: go straight / turn left / turn right / slight left / slight
  right where such a movement exists, no left turn / no right turn where it does not, and no U-turn
  everywhere (the world has no U-turn movements, so attribute 9, U-turn, never occurs).
* Lane association (``TrafficElement.controls``, AV2 lane-segment ids of approach lanes): a light
  controls every lane of its approach; a go-straight / turn / slight-turn sign the approach lanes with
  that movement; a prohibition (no left / right / U-turn) every lane of its approach.

Objects follow `scenery.py`'s (M, 12) box rows. Lights: a grey pole and arm, a dark housing
(``LIGHT_HOUSING_M`` wide x tall, times the magnification) and one lit lamp box in front of it at the
red (top), yellow (middle) or green (bottom) position, in the lamp's colour. Signs: a grey pole and a
bright panel (blue for mandatory directions, white for prohibitions). Sizes are real ones times
`magnification`: at the default and tiny presets' camera scale 1/16 (front image 97 x 128 px, f = 111 px)
a real 0.35 m housing is under 2 px wide beyond 20 m, so traffic elements are drawn 2.5 x real size there
(see `magnification`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .lanes import CityMap, Lane
from .scenery import KIND_PLAIN, OBJECT_COLUMNS, box
from .terrain import Terrain

STREAM_TRAFFIC = 7
"""Random-stream id of traffic elements (the city uses 1-6, world.py 20-21)."""
SIGNAL_SHARE = 0.5
SIGN_SHARE = 0.7
APPROACH_HEADING_TOL_DEG = 25.0
SLIGHT_TURN_DEG = 12.0
TURN_DEG = 35.0
YELLOW_S = 3.0
ALL_RED_S = 1.0
GREEN_RANGE_S = (6.0, 12.0)
SIGN_SETBACK_M = 8.0
ROADSIDE_OFFSET_M = 1.0
LIGHT_HOUSING_M = (0.35, 1.0)
"""Real housing width and height (m); depth is ``LIGHT_DEPTH_M``."""
LIGHT_DEPTH_M = 0.3
LIGHT_BOTTOM_M = 5.0
SIGN_PANEL_M = 0.75
SIGN_BOTTOM_M = 2.0
MAX_MAGNIFICATION = 2.5
REFERENCE_CAMERA_SCALE = 1.0 / 16.0

CATEGORY_LIGHT, CATEGORY_SIGN = 1, 2
RED, GREEN, YELLOW = 1, 2, 3
GO_STRAIGHT, TURN_LEFT, TURN_RIGHT, NO_LEFT, NO_RIGHT, U_TURN, NO_U_TURN, SLIGHT_LEFT, SLIGHT_RIGHT = range(4, 13)
ATTRIBUTE_NAMES = ("unknown", "red", "green", "yellow", "go_straight", "turn_left", "turn_right", "no_left_turn",
                   "no_right_turn", "u_turn", "no_u_turn", "slight_left", "slight_right")
MOVEMENT_OF_SIGN = {GO_STRAIGHT: "straight", TURN_LEFT: "left", TURN_RIGHT: "right", SLIGHT_LEFT: "slight_left",
                    SLIGHT_RIGHT: "slight_right"}
LAMP_RGB = {RED: (255.0, 40.0, 30.0), YELLOW: (255.0, 200.0, 20.0), GREEN: (40.0, 255.0, 110.0)}
HOUSING_RGB = (22.0, 22.0, 26.0)
POLE_RGB = (120.0, 122.0, 125.0)
MANDATORY_RGB = (30.0, 90.0, 235.0)
PROHIBITION_RGB = (245.0, 245.0, 245.0)


def magnification(camera_scale: float) -> float:
    """Size factor of traffic elements: ``MAX_MAGNIFICATION`` (2.5) at camera scale 1/16, falling as
    1/scale to 1 (real size) from scale 0.156 up, so boxes stay a few pixels wide at the small scales."""
    return float(np.clip(MAX_MAGNIFICATION * REFERENCE_CAMERA_SCALE / camera_scale, 1.0, MAX_MAGNIFICATION))


@dataclass
class Approach:
    """Approach lanes of one street end at a junction.

    ``lanes`` AV2 lane-segment ids, right to left; ``movements`` lane id -> set of movement names;
    ``ends`` (n, 2) lane end points (city metres, at the stop line); ``heading`` (2,) unit direction of travel;
    ``width_m`` the lanes' mean width.
    """

    junction: int
    lanes: list[int]
    movements: dict[int, set[str]]
    ends: np.ndarray
    heading: np.ndarray
    width_m: float

    @property
    def right_normal(self) -> np.ndarray:
        return np.array([self.heading[1], -self.heading[0]])

    def all_movements(self) -> set[str]:
        return set().union(*self.movements.values())


@dataclass
class TrafficElement:
    """One traffic light or road sign.

    ``face`` (12,) the housing / panel box row (the object the OpenLane-V2 box is drawn around); ``static``
    (K, 12) its pole / arm / housing / panel rows; lights carry their phase (``cycle_ns``, ``offset_ns``,
    ``green_ns``, ``group`` 0 or 1) and the lamp geometry; ``attribute`` is a sign's fixed attribute.
    """

    id: int
    category: int
    junction: int
    controls: list[int]
    heading: np.ndarray
    face: np.ndarray
    static: np.ndarray
    attribute: int = 0
    cycle_ns: int = 0
    offset_ns: int = 0
    green_ns: int = 0
    group: int = 0
    lamp: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def attribute_at(self, timestamp_ns: int) -> int:
        """OpenLane-V2 attribute at ``timestamp_ns``: a sign's fixed one, a light's red / green / yellow."""
        if self.category == CATEGORY_SIGN:
            return self.attribute
        half = self.cycle_ns // 2
        phase = (int(timestamp_ns) + self.offset_ns + self.group * half) % self.cycle_ns
        if phase < self.green_ns:
            return GREEN
        if phase < self.green_ns + round(YELLOW_S * 1e9):
            return YELLOW
        return RED

    def objects_at(self, timestamp_ns: int) -> np.ndarray:
        """Box rows (K, 12) at ``timestamp_ns``: the static parts plus, for a light, its lit lamp."""
        if self.category == CATEGORY_SIGN:
            return self.static
        state = self.attribute_at(timestamp_ns)
        lamp = self.lamp.copy()
        slot = {RED: 2, YELLOW: 1, GREEN: 0}[state]
        lamp[2] += slot * self.face[6] / 3.0
        lamp[7:10] = LAMP_RGB[state]
        return np.vstack([self.static, lamp])


def _end_heading(lane: Lane) -> np.ndarray:
    """Unit direction of travel (2,) at the end of ``lane`` (mean of its two boundaries' last steps)."""
    d = (lane.left[-1, :2] - lane.left[-2, :2]) + (lane.right[-1, :2] - lane.right[-2, :2])
    return d / max(float(np.linalg.norm(d)), 1e-9)


def _end_point(lane: Lane) -> np.ndarray:
    """Middle (2,) of the end of ``lane`` (city metres)."""
    return 0.5 * (lane.left[-1, :2] + lane.right[-1, :2])


def _turn_deg(h0: np.ndarray, h1: np.ndarray) -> float:
    return float(np.degrees(np.arctan2(h0[0] * h1[1] - h0[1] * h1[0], h0 @ h1)))


def _movement(turn_deg: float) -> str:
    if abs(turn_deg) < SLIGHT_TURN_DEG:
        return "straight"
    side = "left" if turn_deg > 0 else "right"
    return f"slight_{side}" if abs(turn_deg) <= TURN_DEG else side


def find_approaches(cmap: CityMap) -> list[Approach]:
    """Approaches of the city's junctions with >= 3 approaches, in junction then heading order."""
    if len(cmap.junction_nodes) == 0:
        return []
    lanes_of = cmap.lanes
    moves: dict[int, set[str]] = {}
    for lid in sorted(cmap.lanes):
        conn = cmap.lanes[lid]
        if not conn.is_intersection:
            continue
        for src in conn.predecessors:
            if src not in cmap.lanes or cmap.lanes[src].is_intersection:
                continue
            turn = _turn_deg(_end_heading(lanes_of[src]), _end_heading(conn))
            moves.setdefault(src, set()).add(_movement(turn))
    by_junction: dict[int, list[int]] = {}
    for src in sorted(moves):
        end = _end_point(lanes_of[src])
        j = int(np.argmin(np.linalg.norm(cmap.junction_nodes - end, axis=1)))
        by_junction.setdefault(j, []).append(src)
    approaches = []
    for j in sorted(by_junction):
        groups: list[list[int]] = []
        for src in by_junction[j]:
            h = _end_heading(lanes_of[src])
            for g in groups:
                if abs(_turn_deg(_end_heading(lanes_of[g[0]]), h)) < APPROACH_HEADING_TOL_DEG:
                    g.append(src)
                    break
            else:
                groups.append([src])
        if len(groups) < 3:
            continue
        for g in groups:
            h = np.mean([_end_heading(lanes_of[s]) for s in g], axis=0)
            h = h / np.linalg.norm(h)
            rn = np.array([h[1], -h[0]])
            ends = np.array([_end_point(lanes_of[s]) for s in g])
            order = np.argsort(-(ends @ rn))  # rightmost first
            lanes = [g[i] for i in order]
            widths = [float(np.linalg.norm(cmap.lanes[s].left[-1, :2] - cmap.lanes[s].right[-1, :2])) for s in lanes]
            approaches.append(Approach(j, lanes, {s: moves[s] for s in lanes}, ends[order], h, float(np.mean(widths))))
    return approaches


def _sign_options(app: Approach) -> list[int]:
    """Sign attributes consistent with the approach's movements (no U-turns exist: U-turn never)."""
    have = app.all_movements()
    options = [a for a, m in MOVEMENT_OF_SIGN.items() if m in have]
    options += [a for a, m in ((NO_LEFT, "left"), (NO_RIGHT, "right")) if m not in have]
    return sorted([*options, NO_U_TURN])


def sign_controls(app: Approach, attribute: int) -> list[int]:
    """Approach lanes a sign of ``attribute`` controls (right to left)."""
    movement = MOVEMENT_OF_SIGN.get(attribute)
    if movement is None:
        return list(app.lanes)
    return [lid for lid in app.lanes if movement in app.movements[lid]]


def _yaw(h: np.ndarray) -> float:
    return float(np.arctan2(h[1], h[0]))


def _light(app: Approach, terrain: Terrain, mag: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(face row, static rows, lamp row at the green slot) of the light over approach ``app``."""
    rn, yaw = app.right_normal, _yaw(app.heading)
    mid = app.ends.mean(axis=0)
    pole = app.ends[0] + rn * (app.width_m / 2 + ROADSIDE_OFFSET_M)
    z_mid, z_pole = float(terrain.height(mid[0], mid[1])), float(terrain.height(pole[0], pole[1]))
    w, h, d = LIGHT_HOUSING_M[0] * mag, LIGHT_HOUSING_M[1] * mag, LIGHT_DEPTH_M * mag
    bottom = z_mid + LIGHT_BOTTOM_M
    top = bottom + h
    face = np.array(box(mid[0], mid[1], bottom, yaw, d / 2, w / 2, h, HOUSING_RGB, 0.1, KIND_PLAIN))
    arm_c = 0.5 * (mid + pole)
    arm_len = float(np.linalg.norm(pole - mid))
    arm = box(arm_c[0], arm_c[1], top, yaw, 0.08, arm_len / 2 + 0.1, 0.16, POLE_RGB, 0.35, KIND_PLAIN)
    mast = box(pole[0], pole[1], z_pole - 0.3, 0.0, 0.12, 0.12, top + 0.16 - z_pole + 0.3, POLE_RGB, 0.35,
               KIND_PLAIN)
    lamp_c = mid - app.heading * (d / 2 + 0.02)
    lamp = np.array(box(lamp_c[0], lamp_c[1], bottom + h / 3 * 0.1, yaw, 0.02, 0.4 * w, h / 3 * 0.8,
                        (0.0, 0.0, 0.0), 0.9, KIND_PLAIN))
    return face, np.array([face, arm, mast]), lamp


def _sign(app: Approach, terrain: Terrain, mag: float, attribute: int) -> tuple[np.ndarray, np.ndarray]:
    """(panel row, static rows) of the sign at the right roadside of approach ``app``."""
    rn, yaw = app.right_normal, _yaw(app.heading)
    p = app.ends[0] + rn * (app.width_m / 2 + ROADSIDE_OFFSET_M) - app.heading * SIGN_SETBACK_M
    z = float(terrain.height(p[0], p[1]))
    size = SIGN_PANEL_M * mag
    rgb = MANDATORY_RGB if attribute in MOVEMENT_OF_SIGN else PROHIBITION_RGB
    panel = np.array(box(p[0], p[1], z + SIGN_BOTTOM_M, yaw, 0.03, size / 2, size, rgb, 0.8, KIND_PLAIN))
    post = box(p[0] + app.heading[0] * 0.1, p[1] + app.heading[1] * 0.1, z - 0.3, 0.0, 0.05, 0.05,
               SIGN_BOTTOM_M + 0.3 + size / 2, POLE_RGB, 0.35, KIND_PLAIN)
    return panel, np.array([panel, post])


def place_traffic_elements(cmap: CityMap, terrain: Terrain, city_index: int, rng: np.random.Generator,
                           camera_scale: float) -> list[TrafficElement]:
    """All traffic elements of a city (see the module docstring), ids ``(city + 1) * 10**7 + 9 * 10**6 + k``."""
    mag = magnification(camera_scale)
    approaches = find_approaches(cmap)
    out: list[TrafficElement] = []
    base = (city_index + 1) * 10_000_000 + 9_000_000
    by_junction: dict[int, list[Approach]] = {}
    for app in approaches:
        by_junction.setdefault(app.junction, []).append(app)
    for j in sorted(by_junction):
        apps = by_junction[j]
        signalised = rng.uniform() < SIGNAL_SHARE
        green_ns = round(rng.uniform(*GREEN_RANGE_S) * 1e3) * 1_000_000
        cycle_ns = 2 * (green_ns + round((YELLOW_S + ALL_RED_S) * 1e9))
        offset_ns = int(rng.integers(0, cycle_ns))
        axis = _yaw(apps[0].heading) % np.pi
        for app in apps:
            if signalised:
                dev = abs((_yaw(app.heading) % np.pi) - axis)
                group = 0 if min(dev, np.pi - dev) < np.pi / 4 else 1
                face, static, lamp = _light(app, terrain, mag)
                out.append(TrafficElement(base + len(out), CATEGORY_LIGHT, j, list(app.lanes), app.heading, face,
                                          static, cycle_ns=cycle_ns, offset_ns=offset_ns, green_ns=green_ns,
                                          group=group, lamp=lamp))
            if rng.uniform() < SIGN_SHARE:
                options = _sign_options(app)
                attribute = options[int(rng.integers(len(options)))]
                face, static = _sign(app, terrain, mag, attribute)
                out.append(TrafficElement(base + len(out), CATEGORY_SIGN, j, sign_controls(app, attribute),
                                          app.heading, face, static, attribute=attribute))
    return out


def traffic_objects(elements: list[TrafficElement], timestamp_ns: int) -> np.ndarray:
    """Box rows (M, 12) of every element at ``timestamp_ns`` (lamps lit by the colour cycle)."""
    rows = [te.objects_at(timestamp_ns) for te in elements]
    return np.concatenate(rows) if rows else np.zeros((0, OBJECT_COLUMNS))
