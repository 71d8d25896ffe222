"""Sanity tools for the camera rig and the BEV encoder geometry (after lift-splat-shoot's ``lidar_check``).

* ``lidar-overlay``: projects a log's LiDAR sweep into the seven *pre-processed* network-input images with the
  transformed intrinsics, so the whole chain (calibration, resize, crop, extrinsics) is checked at once.
* ``frusta``: which BEV cells the cameras' lift samples reach, computed from the encoder's own pooling table.
* ``ground-splat``: lifts every image pixel's RGB to where its ray meets the ground plane (a one-hot depth),
  splats it with the encoder's pooling tables, voxelises the LiDAR sweep with the LiDAR branch's own
  ``voxelize_points``, and draws the map's lane centrelines on both with ``BevGrid.world_to_grid``: road and
  centrelines line up only if calibration, pre-processing, lift, pooling, voxelisation and the BEV layout all
  agree with the raster targets' convention.

Usage::

    python -m topomask.model.bev.sanity lidar-overlay --log LOG_DIR --preprocess tiny --out overlay.png
    python -m topomask.model.bev.sanity frusta --log LOG_DIR --preset paper --preprocess paper --out frusta.png
    python -m topomask.model.bev.sanity ground-splat --log LOG_DIR --preset tiny --preprocess tiny --out splat.png
"""

from __future__ import annotations

import argparse
import io
from collections.abc import Sequence
from pathlib import Path

import cv2
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import torch

from topomask.io import write_bytes_atomic
from topomask.model.bev.geometry import covering_depth_max, depth_bin_centres
from topomask.model.bev.image_transform import ImagePreprocess, to_unit_float
from topomask.model.bev.lidar import voxelize_points
from topomask.model.bev.presets import IMAGE_PREPROCESS, PRESETS, RING_CAMERAS
from topomask.model.bev.rig import CameraRig, rig_from_calibration
from topomask.model.bev.voxel_pool import build_pooling_table, voxel_pool
from topomask.raster.grid import BevGrid

#: AV2 ring cameras in a 3 x 3 picture layout (None = empty panel).
PANEL_LAYOUT = (("ring_front_left", "ring_front_center", "ring_front_right"),
                ("ring_side_left", None, "ring_side_right"),
                ("ring_rear_left", None, "ring_rear_right"))


def _project(points_ego: np.ndarray, K: np.ndarray, cam_to_ego: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Ego points ``(P, 3)`` -> image pixels ``(P, 2)`` and camera depths ``(P,)`` (no visibility test)."""
    ego_to_cam = np.linalg.inv(cam_to_ego)
    cam = points_ego @ ego_to_cam[:3, :3].T + ego_to_cam[:3, 3]
    uvw = cam @ K.T
    with np.errstate(divide="ignore", invalid="ignore"):
        return uvw[:, :2] / uvw[:, 2:3], cam[:, 2]


def _in_view(uv: np.ndarray, depth: np.ndarray, width: int, height: int, min_depth: float,
             max_depth: float = np.inf) -> np.ndarray:
    return ((depth > min_depth) & (depth < max_depth) & (uv[:, 0] >= 0) & (uv[:, 0] < width) & (uv[:, 1] >= 0)
            & (uv[:, 1] < height))


def project_to_image(points_ego: np.ndarray, K: np.ndarray, cam_to_ego: np.ndarray, width: int, height: int,
                     min_depth: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """Ego points ``(P, 3)`` -> image pixels ``(Q, 2)`` ``(u, v)`` and camera depths ``(Q,)`` of those in view."""
    uv, depth = _project(points_ego, K, cam_to_ego)
    keep = _in_view(uv, depth, width, height, min_depth)
    return uv[keep], depth[keep]


def _png(fig: plt.Figure) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    return buf.getvalue()


def lidar_overlay(log_dir: Path, preprocess: ImagePreprocess, out: Path, cameras: Sequence[str] = RING_CAMERAS,
                  point_size: float = 1.5) -> dict[str, int]:
    """Save the overlay figure; returns the number of LiDAR points drawn per camera."""
    from topomask.av2 import SensorLog, read_lidar_sweep

    log = SensorLog(log_dir)
    rig = rig_from_calibration(log.calibration, cameras, preprocess, log.log_id)
    lidar_ts = int(log.lidar_timestamps()[0])
    points = read_lidar_sweep(log.lidar_path(lidar_ts))[:, :3].astype(np.float64)
    fig, axes = plt.subplots(3, 3, figsize=(12, 7.5))
    counts = {}
    for r, row in enumerate(PANEL_LAYOUT):
        for c, name in enumerate(row):
            ax = axes[r][c]
            ax.axis("off")
            if name is None or name not in cameras:
                continue
            i = cameras.index(name)
            stamps = np.asarray(log.camera_timestamps(name))
            ts = int(stamps[np.argmin(np.abs(stamps - lidar_ts))])
            bgr = cv2.imread(str(log.camera_path(name, ts)), cv2.IMREAD_COLOR)
            if bgr is None:
                raise FileNotFoundError(f"log {log.log_id}, camera {name!r}: cannot read {log.camera_path(name, ts)}")
            image, _ = preprocess(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), log.calibration[name].K, name)
            content = preprocess.content_size(name, bgr.shape[1], bgr.shape[0])
            uv, depth = project_to_image(points, rig.intrinsics[i], rig.cam_to_ego[i], *content)
            counts[name] = len(uv)
            ax.imshow(image.permute(1, 2, 0).numpy(), extent=(0, preprocess.out_width, preprocess.out_height, 0))
            ax.scatter(uv[:, 0], uv[:, 1], c=np.clip(depth, 0, 60), cmap="turbo", s=point_size,
                       vmin=0, vmax=60, linewidths=0)
            ax.set_xlim(0, preprocess.out_width)
            ax.set_ylim(preprocess.out_height, 0)
            ax.set_title(f"{name} ({len(uv)} pts, dt {abs(ts - lidar_ts) / 1e6:.0f} ms)", fontsize=8)
    fig.suptitle(f"LiDAR sweep {lidar_ts} projected into the network inputs ({preprocess.out_width}x"
                 f"{preprocess.out_height}); colour = camera depth 0-60 m\nlog {log.log_id}", fontsize=9)
    write_bytes_atomic(out, _png(fig))
    return counts


def ground_coverage(rig: CameraRig, grid: BevGrid, content_wh: Sequence[tuple[int, int]], max_depth: float,
                    ground_z: float = 0.0) -> np.ndarray:
    """Per camera, which BEV cell centres at height ``ground_z`` (ego metres) project into its image content
    within ``max_depth`` m: ``(N, H_bev, W_bev)`` bool. This is the frustum's geometric footprint."""
    centres = grid.cell_centres().reshape(-1, 2)
    points = np.concatenate([centres, np.full((len(centres), 1), ground_z)], axis=1)
    cover = np.zeros((len(rig.names), len(centres)), dtype=bool)
    for i in range(len(rig.names)):
        uv, depth = _project(points, rig.intrinsics[i], rig.cam_to_ego[i])
        cover[i] = _in_view(uv, depth, *content_wh[i], min_depth=0.1, max_depth=max_depth)
    return cover.reshape(len(rig.names), grid.height, grid.width)


def lift_coverage(rig: CameraRig, grid: BevGrid, image_hw: tuple[int, int], lift_stride: int,
                  depth_min: float, depth_step: float) -> np.ndarray:
    """Per camera, which BEV cells (any Z bin) its lift samples reach: ``(N, H_bev, W_bev)`` bool."""
    depths = depth_bin_centres(depth_min, covering_depth_max(grid, depth_min, depth_step), depth_step)
    feature_hw = (image_hw[0] // lift_stride, image_hw[1] // lift_stride)
    K, E = rig.tensors(torch.float64)
    table = build_pooling_table(K, E, image_hw, feature_hw, depths, grid)
    camera = table.ranks_feat.long() // (feature_hw[0] * feature_hw[1])
    cell = table.ranks_bev.long() % (grid.height * grid.width)
    cover = torch.zeros(len(rig.names), grid.height * grid.width, dtype=torch.bool)
    cover[camera, cell] = True
    return cover.view(len(rig.names), grid.height, grid.width).numpy()


def plot_frusta(rig: CameraRig, grid: BevGrid, ground: np.ndarray, lift: np.ndarray, title: str, out: Path) -> None:
    """Geometric ground footprint per camera (left), cameras per cell (middle), cells reached by lift samples
    (right). Forward is up, left is left (the BevGrid picture)."""
    extent = (grid.y_max, grid.y_min, grid.x_min, grid.x_max)  # imshow: column 0 = y_max on the left
    fig, axes = plt.subplots(1, 3, figsize=(15, 8.5), constrained_layout=True)
    colours = plt.cm.tab10(np.arange(len(rig.names)))
    centres = grid.cell_centres()
    ax = axes[0]
    for i, name in enumerate(rig.names):
        ax.contourf(centres[..., 1], centres[..., 0], ground[i].astype(float), levels=[0.5, 1.5],
                    colors=[colours[i]], alpha=0.35)
        pos, axis = rig.cam_to_ego[i][:3, 3], rig.cam_to_ego[i][:3, 2]  # optical axis in ego
        ax.annotate("", xy=(pos[1] + 8 * axis[1], pos[0] + 8 * axis[0]), xytext=(pos[1], pos[0]),
                    arrowprops=dict(arrowstyle="->", color=colours[i], lw=1.5))
        ax.plot([], [], color=colours[i], lw=6, alpha=0.5, label=name)
    ax.set_xlim(grid.y_max, grid.y_min)
    ax.set_ylim(grid.x_min, grid.x_max)
    ax.set_aspect("equal")
    ax.legend(fontsize=7, loc="lower right")
    ax.set_title("ground (z = 0) footprint per camera; 8 m optical-axis arrows", fontsize=9)
    counts = ground.sum(0)
    im = axes[1].imshow(counts, extent=extent, cmap="viridis", vmin=0, vmax=max(2, counts.max()))
    fig.colorbar(im, ax=axes[1], fraction=0.05, label="cameras seeing the cell at z = 0")
    axes[1].set_title(f"{100 * (counts > 0).mean():.1f}% of cells seen at z = 0, "
                      f"{100 * (counts > 1).mean():.1f}% by >= 2 cameras", fontsize=9)
    reached = lift.any(0)
    axes[2].imshow(reached, extent=extent, cmap="gray", vmin=0, vmax=1)
    axes[2].set_title(f"cells reached by >= 1 lift sample (any Z bin): {100 * reached.mean():.1f}%", fontsize=9)
    for ax in axes:
        ax.set_xlabel("y (m, left positive)")
        ax.set_ylabel("x (m, forward)")
    fig.suptitle(title, fontsize=10)
    write_bytes_atomic(out, _png(fig))


def ground_depth_onehot(rig: CameraRig, image_hw: tuple[int, int], depths: torch.Tensor,
                        ground_z: float = 0.0) -> torch.Tensor:
    """One-hot depth ``(N, H, W, D)`` at the bin where each pixel's ray meets ``z = ground_z`` (ego); zero for rays
    that miss the ground within the depth range."""
    from topomask.model.bev.geometry import feature_pixel_centres

    uu, vv = feature_pixel_centres(image_hw, image_hw)
    pix = torch.stack([uu, vv, torch.ones_like(uu)], -1).numpy()  # (H, W, 3)
    step = float(depths[1] - depths[0])
    edges_lo = float(depths[0]) - step / 2
    onehot = torch.zeros(len(rig.names), *image_hw, len(depths))
    for i in range(len(rig.names)):
        rays = pix @ np.linalg.inv(rig.intrinsics[i]).T  # camera points at depth 1
        rot, trans = rig.cam_to_ego[i][:3, :3], rig.cam_to_ego[i][:3, 3]
        dz = rays @ rot[2]  # ego z change per metre of camera depth
        with np.errstate(divide="ignore", invalid="ignore"):
            depth = (ground_z - trans[2]) / dz
        index = np.floor((depth - edges_lo) / step)
        ok = (dz < 0) & (index >= 0) & (index < len(depths))
        n_h, n_w = np.nonzero(ok)
        onehot[i, n_h, n_w, torch.from_numpy(index[ok].astype(np.int64))] = 1.0
    return onehot


def ground_splat(log_dir: Path, preset: str, preprocess: ImagePreprocess, out: Path,
                 cameras: Sequence[str] = RING_CAMERAS) -> float:
    """Save the ground-splat figure; returns the fraction of BEV cells that received colour."""
    from topomask.av2 import SensorLog, compute_midpoint_line, read_lidar_sweep

    log = SensorLog(log_dir)
    grid = PRESETS[preset]["grid"]
    rig = rig_from_calibration(log.calibration, cameras, preprocess, log.log_id)
    ts = int(log.camera_timestamps(cameras[0])[0])
    images = []
    for name in cameras:
        stamps = np.asarray(log.camera_timestamps(name))
        path = log.camera_path(name, int(stamps[np.argmin(np.abs(stamps - ts))]))
        bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if bgr is None:
            raise FileNotFoundError(f"log {log.log_id}, camera {name!r}: cannot read {path}")
        images.append(preprocess(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), log.calibration[name].K, name)[0])
    image_hw = (preprocess.out_height, preprocess.out_width)
    depths = depth_bin_centres(0.5, covering_depth_max(grid, 0.5, 0.5), 0.5)
    K, E = rig.tensors(torch.float64)
    table = build_pooling_table(K, E, image_hw, image_hw, depths, grid)  # lift at full image resolution
    depth = ground_depth_onehot(rig, image_hw, depths)
    rgb1 = torch.cat([to_unit_float(torch.stack(images)).permute(0, 2, 3, 1), torch.ones(len(cameras), *image_hw, 1)],
                     -1)
    pooled = voxel_pool(depth.reshape(-1), rgb1.reshape(-1, 4), table).view(grid.z_bins, grid.height, grid.width, 4)
    bev = pooled.sum(0)
    colour = (bev[..., :3] / bev[..., 3:].clamp(min=1)).numpy()
    filled = float((bev[..., 3] > 0).float().mean())
    lidar_ts = int(np.asarray(log.lidar_timestamps())[np.argmin(np.abs(np.asarray(log.lidar_timestamps()) - ts))])
    sweep = torch.from_numpy(read_lidar_sweep(log.lidar_path(lidar_ts)))
    voxel, kept = voxelize_points(sweep, grid)  # the LiDAR branch's own voxelisation
    cell = voxel % (grid.height * grid.width)
    hits = torch.bincount(cell, minlength=grid.height * grid.width).float()
    intensity = torch.bincount(cell, weights=kept[:, 3].double(), minlength=grid.height * grid.width).float()
    lidar_bev = torch.where(hits > 0, intensity / hits.clamp(min=1), torch.nan).view(grid.height, grid.width)
    ego_from_city = log.poses.at(ts).inverse()
    fig, axes = plt.subplots(1, 2, figsize=(10, 9.5))
    axes[0].imshow(colour, interpolation="nearest")
    axes[0].set_title(f"camera RGB lifted to the ground plane, splatted ({100 * filled:.0f}% of cells)", fontsize=8)
    axes[1].imshow(lidar_bev.numpy(), interpolation="nearest", cmap="magma")
    axes[1].set_title(f"LiDAR sweep {lidar_ts}: mean intensity per cell (voxelize_points)", fontsize=8)
    for ax in axes:
        for lane in log.map.lane_segments.values():
            centre, _ = compute_midpoint_line(lane.left_boundary, lane.right_boundary)
            rc = grid.world_to_grid(ego_from_city.transform_points(centre)[:, :2])
            ax.plot(rc[:, 1], rc[:, 0], color="cyan" if ax is axes[1] else "red", lw=0.8)
        ax.set_xlim(-0.5, grid.width - 0.5)
        ax.set_ylim(grid.height - 0.5, -0.5)
        ax.set_xlabel("grid column (0 = y_max, left)")
        ax.set_ylabel("grid row (0 = x_max, forward)")
    fig.suptitle(f"{preset} grid; lines: map lane centrelines via BevGrid.world_to_grid\nlog {log.log_id}, "
                 f"camera t {ts}", fontsize=9)
    write_bytes_atomic(out, _png(fig))
    return filled


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description="BEV encoder sanity plots")
    sub = parser.add_subparsers(dest="tool", required=True)
    for name in ("lidar-overlay", "frusta", "ground-splat"):
        p = sub.add_parser(name)
        p.add_argument("--log", type=Path, required=True, help="an AV2-layout sensor log directory")
        p.add_argument("--preprocess", choices=sorted(IMAGE_PREPROCESS), default="tiny")
        p.add_argument("--source-factor", type=float, default=None,
                       help="images are this times AV2 resolution (e.g. 1 for real AV2 calibration with the tiny "
                            "preprocess); default: the preset's own")
        p.add_argument("--out", type=Path, required=True)
        if name in ("frusta", "ground-splat"):
            p.add_argument("--preset", choices=sorted(PRESETS), default="tiny")
    args = parser.parse_args(argv)
    preprocess = IMAGE_PREPROCESS[args.preprocess]
    if args.source_factor is not None:
        target = preprocess.out_width / ImagePreprocess.paper().out_width * ImagePreprocess.paper().scale
        preprocess = ImagePreprocess.paper_scaled(args.source_factor, target)
    if args.tool == "lidar-overlay":
        counts = lidar_overlay(args.log, preprocess, args.out)
        print(f"wrote {args.out}; points per camera: {counts}")
        return
    if args.tool == "ground-splat":
        filled = ground_splat(args.log, args.preset, preprocess, args.out)
        print(f"wrote {args.out}; cells coloured: {100 * filled:.1f}%")
        return
    from topomask.av2 import read_calibration

    preset = PRESETS[args.preset]
    calib = read_calibration(args.log)
    rig = rig_from_calibration(calib, RING_CAMERAS, preprocess, args.log.name)
    grid = preset["grid"]
    content = [preprocess.content_size(name, calib[name].width, calib[name].height) for name in RING_CAMERAS]
    max_depth = covering_depth_max(grid, preset["depth_min"], preset["depth_step"])
    ground = ground_coverage(rig, grid, content, max_depth)
    lift = lift_coverage(rig, grid, (preprocess.out_height, preprocess.out_width), preset["lift_stride"],
                         preset["depth_min"], preset["depth_step"])
    plot_frusta(rig, grid, ground, lift, f"camera frusta over the {args.preset} BEV grid ({grid.height}x{grid.width}, "
                f"{grid.resolution} m), inputs {preprocess.out_width}x{preprocess.out_height}\nlog {args.log.name}",
                args.out)
    print(f"wrote {args.out}; cells seen at z = 0: {100 * ground.any(0).mean():.1f}%, reached by lift samples: "
          f"{100 * lift.any(0).mean():.1f}%")


if __name__ == "__main__":
    main()
