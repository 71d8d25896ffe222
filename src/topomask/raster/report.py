"""Regenerate the oracle tables and figures of ``docs/mask-representation.md``.

Run from the repository root::

    .venv/bin/python -m topomask.raster.report            # tables + figures into docs/
    .venv/bin/python -m topomask.raster.report --no-figures

The tables replace the text between ``<!-- oracle:NAME:start -->`` and ``<!-- oracle:NAME:end -->``
markers in the document (written atomically); the figures go to ``docs/raster/*.png``. Real AV2
frames come from av2-api's real test logs through ``topomask.gt`` when both are present (where they are looked
for and where they come from: ``docs/reference/data-formats.md``, "Real test data").
"""

from __future__ import annotations

import argparse
import io
import re
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from topomask.io import write_bytes_atomic
from topomask.raster.decode import decode_masks
from topomask.raster.decode_options import VARIANT_NAMES, DecodeOptions
from topomask.raster.direction import QuadDirection
from topomask.raster.grid import BevGrid
from topomask.raster.oracle import (
    ORACLE_CONFIGS,
    dividers_as_lanes,
    gt_lanes,
    hand_built_gt,
    oracle_table,
    real_av2_gt,
)
from topomask.raster.targets import build_targets

REPO = Path(__file__).resolve().parents[3]
AV2_DATA = REPO / ".." / "shared" / "data" / "av2-api-testdata"
DOC = REPO / "docs" / "mask-representation.md"
FIG_DIR = REPO / "docs" / "raster"


def _markdown(rows: list[dict[str, Any]], first: str) -> str:
    head = f"| {first} | mean Chamfer (cm) | max Chamfer (cm) | DET_l | DET_l_ch |\n|---|---:|---:|---:|---:|\n"
    return head + "".join(f"| {r['label']} | {r['chamfer_mean_cm']:.1f} | {r['chamfer_max_cm']:.1f} | "
                          f"{r['DET_l']:.3f} | {r['DET_l_ch']:.3f} |\n" for r in rows)


def proposal_table(gt: Mapping[Any, Any], grid: BevGrid) -> str:
    """The oracle proposal / ablation table for the paper's fit (label axis) and the principal-axis fit, P4+arc."""
    rows = []
    for axis in ("label", "principal"):
        for r in oracle_table(gt, grid, DecodeOptions(fit_axis=axis)):
            rows.append({**r, "label": f"{r['config']}, {axis} axis"})
    return _markdown(rows, "configuration (P4+arc, tau 0.95)")


def variant_table(gt: Mapping[Any, Any], grid: BevGrid) -> str:
    """The oracle post-processing table (multi-point proposals, offset + height) for every variant and fit axis."""
    rows = []
    for axis in ("label", "principal"):
        for variant in VARIANT_NAMES:
            r = oracle_table(gt, grid, DecodeOptions(variant=variant, fit_axis=axis), configs=(ORACLE_CONFIGS[2],))[0]
            rows.append({**r, "label": f"{variant}, {axis} axis"})
    return _markdown(rows, "variant (multi-point)")


def _count(gt: Mapping[Any, Any]) -> str:
    return f"{len(gt)} frames, {sum(len(f['annotation']['lane_centerline']) for f in gt.values())} lines"


def synth_gt(root: Path) -> dict[Any, Any]:
    """GT frames of a small synthetic world (``topomask.synth`` preset ``tiny``, one log per city) built in ``root``."""
    from topomask.synth import generate_world, make_config

    cfg = make_config("tiny", seed=0, logs_per_city=1, keyframes_per_log=4, workers=1,
                      lidar={"beams": 4, "azimuth_steps": 90})
    return real_av2_gt(generate_world(cfg, out=root, progress=False), frames_per_log=4)


def replace_block(text: str, name: str, body: str) -> str:
    """Replace the body between the ``oracle:NAME`` markers (both must exist)."""
    pattern = re.compile(rf"(<!-- oracle:{name}:start -->\n).*?(<!-- oracle:{name}:end -->)", re.S)
    if not pattern.search(text):
        raise ValueError(f"{DOC}: missing markers <!-- oracle:{name}:start --> / <!-- oracle:{name}:end -->")
    return pattern.sub(lambda m: m.group(1) + body + m.group(2), text)


def write_tables(doc: Path = DOC) -> None:
    grid = BevGrid.paper()
    hand = hand_built_gt()
    blocks = {"hand-proposals": f"Hand-built frames ({_count(hand)}).\n\n" + proposal_table(hand, grid),
              "hand-variants": variant_table(hand, grid)}
    if AV2_DATA.is_dir():
        try:
            real = real_av2_gt(AV2_DATA)
        except ImportError as exc:
            blocks["real-proposals"] = f"Not generated: topomask.gt is not available ({exc}).\n"
        else:
            blocks["real-proposals"] = f"Real AV2 frames ({_count(real)}).\n\n" + proposal_table(real, grid)
            blocks["real-variants"] = variant_table(real, grid)
            far = real_av2_gt(AV2_DATA, half_range="r100")
            far_grid = BevGrid.long_range()
            blocks["real-long-range"] = (f"Real AV2 frames at +-100 m ({_count(far)}) on `BevGrid.long_range()` "
                                         f"({far_grid.height} x {far_grid.width} at {far_grid.resolution} m).\n\n"
                                         + proposal_table(far, far_grid))
            dividers = dividers_as_lanes(real)
            blocks["real-dividers"] = f"Lane dividers of the same frames ({_count(dividers)}).\n\n" + \
                proposal_table(dividers, grid)
    with tempfile.TemporaryDirectory(prefix="raster-oracle-synth-") as tmp:
        synth = synth_gt(Path(tmp) / "world")
        blocks["synth-proposals"] = f"Synthetic world frames ({_count(synth)}).\n\n" + proposal_table(synth, grid)
        blocks["synth-variants"] = variant_table(synth, grid)
    text = doc.read_text()
    for name, body in blocks.items():
        text = replace_block(text, name, body)
    write_bytes_atomic(doc, text.encode())


def _save(fig: Any, out: Path) -> None:
    import matplotlib.pyplot as plt

    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=110)
    plt.close(fig)
    write_bytes_atomic(out, buffer.getvalue())


def _label_colours() -> dict[int, str]:
    return {QuadDirection.UP: "tab:red", QuadDirection.DOWN: "tab:blue", QuadDirection.LEFT: "tab:green",
            QuadDirection.RIGHT: "tab:orange"}


def figure_targets(out: Path) -> None:
    """Mask, band, offset field, height field of one curved hilly lane, and a frame's quad-direction labels."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    grid = BevGrid.paper()
    s = np.linspace(-20, 20, 400)
    lane = np.stack([s, 2.0 + s**2 / 60.0, 0.6 * np.sin(s / 8.0)], 1)
    t = build_targets([lane], grid)
    rc = grid.world_to_grid(lane[:, :2])
    rows, cols = slice(55, 145), slice(20, 75)
    fig, axes = plt.subplots(1, 4, figsize=(16, 6.5))
    ax = axes[0]
    ax.imshow(t.fg[0][rows, cols] * 0.4 + t.masks[0][rows, cols] * 0.6, cmap="Greys", vmin=0, vmax=1)
    ax.plot(rc[:, 1] - cols.start, rc[:, 0] - rows.start, "r-", lw=1)
    ax.set_title("4-px mask (black) in the ||O|| < 4 px band (grey)")
    ax = axes[1]
    ii, jj = np.nonzero(t.fg[0][rows, cols])
    keep = (ii % 3 == 0) & (jj % 2 == 0)
    ii, jj = ii[keep], jj[keep]
    o = t.offsets[0][:, rows, cols][:, ii, jj]
    ax.quiver(jj, ii, o[1], o[0], angles="xy", scale_units="xy", scale=1, width=0.003, color="tab:blue")
    ax.plot(rc[:, 1] - cols.start, rc[:, 0] - rows.start, "r-", lw=1)
    ax.set_xlim(-0.5, cols.stop - cols.start - 0.5)
    ax.set_ylim(rows.stop - rows.start - 0.5, -0.5)
    ax.set_aspect("equal")
    ax.set_title("offset O: pixel centre -> closest curve point")
    ax = axes[2]
    hmap = np.where(t.fg[0], t.heights[0], np.nan)[rows, cols]
    im = ax.imshow(hmap, cmap="viridis")
    fig.colorbar(im, ax=ax, fraction=0.05, label="normalised height h = (z + 10) / 20")
    ax.set_title("height target of the closest point")
    ax = axes[3]
    frame = hand_built_gt()[("oracle", "hand-built", "2")]
    lanes = gt_lanes(frame)
    targets = build_targets(lanes, grid)
    colours = _label_colours()
    for lane_pts, label in zip(lanes, targets.labels):
        ax.plot(lane_pts[:, 1], lane_pts[:, 0], "-", color=colours[int(label)], lw=2,
                label=QuadDirection(int(label)).name)
        mid = len(lane_pts) // 2
        ax.annotate("", xy=(lane_pts[mid + 1, 1], lane_pts[mid + 1, 0]), xytext=(lane_pts[mid, 1], lane_pts[mid, 0]),
                    arrowprops={"arrowstyle": "->", "color": colours[int(label)], "lw": 2})
    handles, names = ax.get_legend_handles_labels()
    ax.legend(dict(zip(names, handles)).values(), dict(zip(names, handles)).keys(), loc="lower left")
    ax.set_xlim(25, -25)
    ax.set_ylim(-50, 50)
    ax.set_aspect("equal")
    ax.set_xlabel("y (m, left is left)")
    ax.set_ylabel("x (m, forward)")
    ax.set_title("quad-direction labels (crossroads)")
    for ax in axes[:3]:
        ax.set_xlabel("column (y decreases ->)")
        ax.set_ylabel("row (x decreases ->)")
    fig.tight_layout()
    _save(fig, out)


def figure_decoding(out: Path) -> None:
    """Coarse / single / multi proposals and the P4+arc fits (label vs principal axis) of a right turn."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    grid = BevGrid.paper()
    theta = np.linspace(0, np.pi / 2, 200)
    turn = np.stack([5.0 + 12.0 * np.sin(theta), -1.75 - 12.0 * (1 - np.cos(theta)), np.zeros_like(theta)], 1)
    t = build_targets([turn], grid)
    prob = t.masks.astype(np.float32)
    ii, jj = np.nonzero(t.masks[0])
    cells = grid.grid_to_world(np.stack([ii, jj], 1).astype(float))
    multi = grid.grid_to_world(np.stack([ii, jj], 1) + t.offsets[0][:, ii, jj].T)
    fig, axes = plt.subplots(1, 2, figsize=(13, 6.5))
    ax = axes[0]
    ax.scatter(cells[:, 1], cells[:, 0], s=8, c="lightgrey", label="mask cells")
    for proposal, style, name in (("none", "ks", "coarse (baseline)"), ("single", "b^", "single-point")):
        pts, _ = decode_masks(prob, t.labels, t.offsets, t.heights, grid, proposal=proposal, variant="none",
                              n_points=60)
        ax.plot(pts[0, :, 1], pts[0, :, 0], style, ms=4, label=f"{name} proposals")
    ax.scatter(multi[:, 1], multi[:, 0], s=4, c="tab:green", label="multi-point proposals")
    ax.plot(turn[:, 1], turn[:, 0], "r-", lw=1, label="GT")
    ax.set_title("proposals (label UP: row-wise expectation)")
    ax = axes[1]
    ax.plot(turn[:, 1], turn[:, 0], "r-", lw=3, alpha=0.4, label="GT")
    for axis, style in (("label", "o-"), ("principal", "s--")):
        pts, _ = decode_masks(prob, t.labels, t.offsets, t.heights, grid, fit_axis=axis)
        ax.plot(pts[0, :, 1], pts[0, :, 0], style, ms=5, label=f"multi + P4+arc, {axis} axis")
    ax.set_title("decoded 11 points")
    for ax in axes:
        ax.set_aspect("equal")
        ax.invert_xaxis()
        ax.set_xlabel("y (m)")
        ax.set_ylabel("x (m)")
        ax.legend(loc="lower left", fontsize=8)
    fig.tight_layout()
    _save(fig, out)


def main() -> None:
    parser = argparse.ArgumentParser(description="Regenerate the oracle tables and figures of the mask docs")
    parser.add_argument("--no-figures", action="store_true")
    parser.add_argument("--no-tables", action="store_true")
    args = parser.parse_args()
    if not args.no_tables:
        write_tables()
    if not args.no_figures:
        FIG_DIR.mkdir(parents=True, exist_ok=True)
        figure_targets(FIG_DIR / "targets.png")
        figure_decoding(FIG_DIR / "decoding.png")


if __name__ == "__main__":
    main()
