"""Builders for the topomask.lit tests: tiny configs, random-but-plausible batches, frames written to disk."""

from __future__ import annotations

import numpy as np
import torch

from topomask.model.bev.presets import RING_CAMERAS, TINY_GRID
from topomask.model.targets import LaneTargets
from topomask.raster import build_targets

IMAGE_HW = (96, 128)
YAWS_DEG = (0, 45, -45, 135, -135, 90, -90)


def camera_rig(batch: int, cameras: int = 7, image_hw: tuple[int, int] = IMAGE_HW) -> tuple[torch.Tensor, torch.Tensor]:
    """Ring cameras 1.6 m up, looking outwards: intrinsics (B, N, 3, 3), camera -> ego (B, N, 4, 4)."""
    h, w = image_hw
    K = torch.tensor([[w / 2, 0.0, w / 2], [0.0, w / 2, h / 2], [0.0, 0.0, 1.0]])
    poses = []
    for yaw in np.radians(YAWS_DEG[:cameras]):
        forward = [np.cos(yaw), np.sin(yaw), 0.0]
        right = [np.sin(yaw), -np.cos(yaw), 0.0]
        down = [0.0, 0.0, -1.0]
        pose = np.eye(4)
        pose[:3, :3] = np.stack([right, down, forward], axis=1)
        pose[:3, 3] = [1.0, 0.0, 1.6]
        poses.append(pose)
    cam_to_ego = torch.as_tensor(np.stack(poses), dtype=torch.float32)
    return K.expand(batch, cameras, 3, 3).clone(), cam_to_ego.expand(batch, -1, -1, -1).clone()


def lane_polylines(variant: int) -> list[np.ndarray]:
    """A straight lane, its successor and a left-curving branch (ego metres)."""
    y0 = 1.75 * (variant % 3) - 1.75
    xs = np.linspace(-40.0, 0.0, 20)
    first = np.stack([xs, np.full_like(xs, y0), np.zeros_like(xs)], 1)
    xs2 = np.linspace(0.0, 40.0, 20)
    second = np.stack([xs2, np.full_like(xs2, y0), 0.02 * xs2], 1)
    t = np.linspace(0.0, 1.0, 20)
    branch = np.stack([20 * t, y0 + 15 * t**2, np.zeros_like(t)], 1)
    return [first, second, branch]


def frame_targets(variant: int) -> LaneTargets:
    lines = lane_polylines(variant)
    topology = np.zeros((3, 3), dtype=np.float32)
    topology[0, 1] = topology[0, 2] = 1.0
    return LaneTargets.from_frame_targets(build_targets(lines, TINY_GRID), topology)


def random_batch(batch: int, use_lidar: bool, seed: int = 0, cameras: int = 7,
                 image_hw: tuple[int, int] = IMAGE_HW) -> dict:
    """Random images of a plausible rig, random LiDAR points and real raster targets of hand-made lanes."""
    gen = torch.Generator().manual_seed(seed)
    intrinsics, cam_to_ego = camera_rig(batch, cameras, image_hw)
    lidar = None
    if use_lidar:
        lidar = []
        for _ in range(batch):
            xyz = (torch.rand(500, 3, generator=gen) - 0.5) * torch.tensor([90.0, 45.0, 4.0])
            lidar.append(torch.cat([xyz, torch.rand(500, 1, generator=gen) * 255], 1))
    return {
        "keys": [("train", f"seg{seed}", str(i)) for i in range(batch)],
        "images": torch.rand(batch, cameras, 3, *image_hw, generator=gen),
        "intrinsics": intrinsics,
        "cam_to_ego": cam_to_ego,
        "lidar": lidar,
        "targets": [frame_targets(seed + i) for i in range(batch)],
    }


def tiny_config(attention: str = "bda", matcher: str = "ml1m", lidar: bool = False, offset: bool = True,
                height: bool = True, bezier: bool | None = True, cameras: int = 7) -> dict:
    """The composed-config subset the module factory reads, from the real conf/ files (model=tiny_recipe) and the
    Python BEV preset ``tiny`` (the preset conf/bev/resnet18.yaml mirrors)."""
    from omegaconf import OmegaConf

    from topomask.harness.resolvers import CONF_DIR

    model = OmegaConf.to_container(OmegaConf.load(CONF_DIR / "model" / "tiny_recipe.yaml"))
    heads = {"offset": offset, "height": height}
    if bezier is not None:
        heads["bezier"] = bezier
    return {
        "model": model,
        "attention": OmegaConf.to_container(OmegaConf.load(CONF_DIR / "attention" / f"{attention}.yaml")),
        "matcher": OmegaConf.to_container(OmegaConf.load(CONF_DIR / "matcher" / f"{matcher}.yaml")),
        "heads": heads,
        "bev": {"preset": "tiny", "overrides": {"camera_names": list(RING_CAMERAS[:cameras])}},
        "sensor": {"use_lidar": lidar},
    }


FRONT = "ring_front_center"
SOURCE_WH = {"front": (97, 128), "other": (128, 97)}  # 1/16 of the AV2 ring images (width, height)


def write_frames(root, num_frames: int, lidar: bool = True) -> dict:
    """OpenLane-V2 frames with noise JPEGs for the seven ring cameras and LiDAR feathers under ``root``."""
    import cv2
    import pyarrow as pa
    import pyarrow.feather as feather

    gen = np.random.default_rng(0)
    _, cam_to_ego = camera_rig(1)
    frames = {}
    for f in range(num_frames):
        ts = str(315969904000000000 + f * 100_000_000)
        sensor = {}
        for c, cam in enumerate(RING_CAMERAS):
            w, h = SOURCE_WH["front" if cam == FRONT else "other"]
            rel = f"log0/sensors/cameras/{cam}/{ts}.jpg"
            (root / rel).parent.mkdir(parents=True, exist_ok=True)
            cv2.imwrite(str(root / rel), gen.integers(0, 255, (h, w, 3), dtype=np.uint8))
            pose = cam_to_ego[0, c].double().numpy()
            sensor[cam] = {"image_path": rel,
                           "extrinsic": {"rotation": pose[:3, :3], "translation": pose[:3, 3]},
                           "intrinsic": {"K": np.array([[w / 2, 0, w / 2], [0, w / 2, h / 2], [0, 0, 1.0]]),
                                         "distortion": np.zeros(3)}}
        lines = lane_polylines(f)
        topology = np.zeros((3, 3), dtype=np.int8)
        topology[0, 1] = topology[0, 2] = 1
        frame = {
            "segment_id": "seg0", "timestamp": int(ts), "sensor": sensor,
            "pose": {"rotation": np.eye(3), "translation": np.zeros(3)},
            "meta_data": {"source": "topomask-synth", "source_id": "log0", "city": "SYN"},
            "lidar_path": None,
            "annotation": {"lane_centerline": [{"id": i, "points": p.astype(np.float32),
                                                "is_intersection_or_connector": False} for i, p in enumerate(lines)],
                           "traffic_element": [], "topology_lclc": topology,
                           "topology_lcte": np.zeros((3, 0), dtype=np.int8), "lane_divider": []},
        }
        if lidar:
            rel = f"log0/sensors/lidar/{ts}.feather"
            (root / rel).parent.mkdir(parents=True, exist_ok=True)
            xyz = (gen.random((400, 3)) - 0.5) * [90.0, 45.0, 4.0]
            table = pa.table({"x": xyz[:, 0].astype(np.float32), "y": xyz[:, 1].astype(np.float32),
                              "z": xyz[:, 2].astype(np.float32),
                              "intensity": gen.integers(0, 255, 400).astype(np.uint8)})
            feather.write_feather(table, str(root / rel))
            frame["lidar_path"] = rel
        frames[("train", "seg0", ts)] = frame
    return frames
