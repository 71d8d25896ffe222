"""Traffic elements in the synthetic world: the switch, placement rules, colour cycle and the side file.

One tiny world with ``traffic_elements`` on is generated per module (~20 s on 2 cores); the lane-only
world of ``tiny_world`` (same seed and preset) is the reference for what must not change.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from topomask.synth import generate_world, make_config
from topomask.synth.config import config_hash
from topomask.synth.traffic import (
    CATEGORY_LIGHT,
    CATEGORY_SIGN,
    GREEN,
    MOVEMENT_OF_SIGN,
    NO_LEFT,
    NO_RIGHT,
    NO_U_TURN,
    RED,
    U_TURN,
    YELLOW,
    find_approaches,
    magnification,
)
from topomask.synth.traffic_boxes import SIDE_FILE
from topomask.synth.world import _city, city_traffic_elements

HASHES_BEFORE_TRAFFIC_ELEMENTS = {("default", 0): "edf7caebe4235cc5", ("tiny", 3): "ee243ccbe375ea45"}
"""config_hash at commit 7103fea, before WorldConfig.traffic_elements existed."""


@pytest.fixture(scope="module")
def te_cfg():
    return make_config("tiny", seed=3, workers=2, traffic_elements=True)


@pytest.fixture(scope="module")
def te_world(tmp_path_factory: pytest.TempPathFactory, te_cfg) -> Path:
    return generate_world(te_cfg, tmp_path_factory.mktemp("synth-te") / "world", progress=False)


def test_lane_only_config_hash_is_unchanged_and_traffic_elements_change_it() -> None:
    for (preset, seed), digest in HASHES_BEFORE_TRAFFIC_ELEMENTS.items():
        off = make_config(preset, seed=seed)
        assert config_hash(off) == digest
        assert "traffic_elements" not in off.to_dict()
        on = make_config(preset, seed=seed, traffic_elements=True)
        assert config_hash(on) != digest and on.to_dict()["traffic_elements"] is True


def test_bad_switch_value_fails_naming_the_field() -> None:
    with pytest.raises(ValueError, match="traffic_elements"):
        make_config("tiny", traffic_elements="yes")


def test_magnification_keeps_tiny_boxes_visible_and_real_size_at_high_resolution() -> None:
    assert magnification(1 / 16) == pytest.approx(2.5)
    assert magnification(1 / 8) == pytest.approx(1.25)
    assert magnification(0.5) == 1.0


def test_lane_only_world_writes_no_side_file(log_dirs: list[Path]) -> None:
    assert not any((d / SIDE_FILE).exists() for d in log_dirs)


def test_traffic_elements_change_only_images_lidar_and_add_the_side_file(tiny_world: Path, te_world: Path) -> None:
    """Placement draws from its own stream: poses, maps, calibration and ground heights are those of the
    lane-only world (logs matched by city and index, since log ids follow the config hash)."""
    def logs(root: Path) -> dict:
        doc = json.loads((root / "world.json").read_text())
        return {(m["city"], m["log_index"]): root / "logs" / lid for lid, m in doc["logs"].items()}

    off, on = logs(tiny_world), logs(te_world)
    assert off.keys() == on.keys()
    for key, d_off in off.items():
        d_on = on[key]
        assert (d_on / SIDE_FILE).is_file()
        for name in ("city_SE3_egovehicle.feather", "calibration/intrinsics.feather",
                     "calibration/egovehicle_SE3_sensor.feather"):
            assert (d_on / name).read_bytes() == (d_off / name).read_bytes(), (key, name)
        map_off = {f.name.replace(d_off.name, "<log>"): f.read_bytes() for f in (d_off / "map").iterdir()}
        map_on = {f.name.replace(d_on.name, "<log>"): f.read_bytes() for f in (d_on / "map").iterdir()}
        assert map_on == map_off, key


def test_signs_are_consistent_with_the_movements_and_lights_control_their_approach(te_cfg) -> None:
    n_lights = n_signs = 0
    for index in range(te_cfg.n_cities):
        city = _city(te_cfg, index)
        approaches = {a.lanes[0]: a for a in find_approaches(city.cmap)}
        for te in city_traffic_elements(te_cfg, city):
            app = next(a for a in approaches.values() if set(te.controls) <= set(a.lanes) and a.junction == te.junction
                       and np.allclose(a.heading, te.heading))
            assert te.controls, te.id
            if te.category == CATEGORY_LIGHT:
                n_lights += 1
                assert te.controls == app.lanes
                continue
            n_signs += 1
            assert te.category == CATEGORY_SIGN and te.attribute != U_TURN  # the world has no U-turn movements
            movement = MOVEMENT_OF_SIGN.get(te.attribute)
            if movement is not None:
                assert all(movement in app.movements[lid] for lid in te.controls)
                assert all(movement not in app.movements[lid] for lid in set(app.lanes) - set(te.controls))
            else:
                assert te.attribute in (NO_LEFT, NO_RIGHT, NO_U_TURN) and te.controls == app.lanes
                banned = {NO_LEFT: "left", NO_RIGHT: "right"}.get(te.attribute)
                assert banned not in app.all_movements()
    assert n_lights >= 10 and n_signs >= 10


def test_light_colour_cycles_deterministically_and_opposite_phase_groups_differ(te_cfg) -> None:
    lights = [te for te in city_traffic_elements(te_cfg, _city(te_cfg, 0)) if te.category == CATEGORY_LIGHT]
    te = lights[0]
    stamps = np.arange(0, te.cycle_ns, 100_000_000) + 315_960_000_000_000_000
    states = np.array([te.attribute_at(int(t)) for t in stamps])
    share = {c: float(np.mean(states == c)) for c in (RED, GREEN, YELLOW)}
    assert share[GREEN] == pytest.approx(te.green_ns / te.cycle_ns, abs=0.01)
    assert share[YELLOW] == pytest.approx(3e9 / te.cycle_ns, abs=0.01)
    assert share[RED] == pytest.approx(0.5 + 1e9 / te.cycle_ns, abs=0.01)
    assert [te.attribute_at(int(t)) for t in stamps] == list(states)  # a function of the timestamp only
    partners = [o for o in lights if o.junction == te.junction and o.group != te.group]
    for other in partners:
        both_green = [te.attribute_at(int(t)) == GREEN == other.attribute_at(int(t)) for t in stamps]
        assert not any(both_green)


def test_side_file_lists_front_camera_boxes_inside_the_image(te_world: Path) -> None:
    doc_world = json.loads((te_world / "world.json").read_text())
    n_boxes = 0
    for log_id, meta in doc_world["logs"].items():
        doc = json.loads((te_world / "logs" / log_id / SIDE_FILE).read_text())
        w, h = doc["image_size"]
        assert doc["camera"] == "ring_front_center" and [w, h] == [97, 128]
        assert sorted(int(t) for t in doc["frames"]) == meta["keyframe_timestamps_ns"]
        controls = {e["id"]: e["controls"] for e in doc["elements"]}
        for entries in doc["frames"].values():
            for e in entries:
                (x1, y1), (x2, y2) = e["points"]
                assert 0 <= x1 < x2 <= w and 0 <= y1 < y2 <= h
                assert e["category"] in (1, 2) and 1 <= e["attribute"] <= 12 and controls[e["id"]]
                assert (e["attribute"] <= 3) == (e["category"] == 1)
                n_boxes += 1
    assert n_boxes >= 15
