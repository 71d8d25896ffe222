"""GPU memory of one ``recipe=paper`` training step, modelled from what autograd saves, measured on CPU.

The step's peak on a GPU is about: the tensors saved for backward (:class:`topomask.lit.saved_tensors.SavedTensorMeter`,
per module, in bf16-mixed's dtypes: the forward runs under CPU autocast bf16), times the batch, plus the fp32
weights, their gradients and AdamW's two moments. What it leaves out is named in the output: the backward pass's
transient buffers and the allocator's fragmentation (``torch.cuda.max_memory_allocated`` on a GPU measures them;
``benchmarks/gpu_check.py`` prints it).

The saved bytes of the image branches grow with the number of image pixels and nothing else, so the step is measured
at two reduced image sizes and each module's bytes are extrapolated linearly in pixels to the paper's inputs
(7 cameras at 736 x 1024, the TE branch's front image at 1024 x 800); the BEV grid (200 x 104 x 20), the 200 queries
and the loss run at the paper's sizes throughout. ``--check`` instead measures at a third size, four times the
larger one's pixels, and prints the linear prediction there (the real sizes need more than this machine's 24 GB).

Prints a table (GiB per module at batch 1 and at ``--batch``), the modelled peak against ``--budget-gib`` and
``GPU_MEMORY_RESULT <json>``.

Example::

    python benchmarks/gpu_memory_model.py --batch 8
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import torch
from omegaconf import OmegaConf

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests.lit.builders: the test rig

from tests.lit.builders import camera_rig

from topomask.harness.resolvers import CONF_DIR
from topomask.lit.factory import module_from_config
from topomask.lit.saved_tensors import SavedTensorMeter
from topomask.model.bev import rig_digest
from topomask.model.targets import LaneTargets
from topomask.model.te import TeTargets
from topomask.raster import BevGrid, build_targets

RESULT_TAG = "GPU_MEMORY_RESULT "
GIB = 2**30
CAMERA_HW = (736, 1024)  # ImagePreprocess.paper(): 7 cameras
TE_HW = (1024, 800)  # TeImageTransform(0.5) of the 1550 x 2048 front camera, padded to multiples of 32
SMALL = {"camera": [(64, 96), (128, 192)], "te": [(96, 64), (192, 128)]}
IMAGE_REGIONS = {"bev.backbone": "camera", "bev.lift": "camera", "bev.pool": "camera", "te_branch": "te"}


def load(group: str, name: str) -> dict:
    return OmegaConf.to_container(OmegaConf.load(CONF_DIR / group / f"{name}.yaml"))


def paper_module(te: bool) -> torch.nn.Module:
    """``recipe=paper``'s model (BDA + ML1M, ResNet-50 BEV encoder, 200 queries; with ``te`` its TE branch)."""
    torch.manual_seed(0)
    paper_te = {"size": "paper", "sizes": {"paper": {"backbone": {"weights": None}}}}  # as recipe=paper, offline
    te_cfg = OmegaConf.to_container(OmegaConf.merge(load("te", "on"), paper_te)) if te else load("te", "off")
    cfg = {"model": load("model", "paper"), "attention": load("attention", "bda"), "matcher": load("matcher", "ml1m"),
           "heads": load("heads", "default"), "bev": {"preset": "paper", "overrides": {"weights": None}},
           "sensor": {"use_lidar": False}, "te": te_cfg}
    return module_from_config(cfg).train()


def paper_batch(camera_hw: tuple[int, int], te_hw: tuple[int, int] | None) -> dict:
    """One sample: 7 images of ``camera_hw``, one lane's targets on the paper grid, one traffic element."""
    gen = torch.Generator().manual_seed(0)
    line = torch.stack([torch.linspace(-45, 45, 30), torch.full((30,), 1.5), torch.zeros(30)], 1).double().numpy()
    targets = LaneTargets.from_frame_targets(build_targets([line], BevGrid.paper()), torch.zeros(1, 1).numpy())
    intrinsics, cam_to_ego = camera_rig(1, 7, camera_hw)
    batch = {"images": torch.rand(1, 7, 3, *camera_hw, generator=gen), "intrinsics": intrinsics,
             "cam_to_ego": cam_to_ego, "lidar": None, "targets": [targets],
             "rigs": [rig_digest(intrinsics[0], cam_to_ego[0])]}
    if te_hw is not None:
        batch.update(te_images=torch.rand(1, 3, *te_hw, generator=gen), te_sizes=torch.tensor([[1550, 2048]]),
                     te_targets=[TeTargets(torch.tensor([[0.5, 0.3, 0.05, 0.1]]), torch.tensor([3]),
                                           torch.ones(1, 1))])
    return batch


def saved_bytes(module: torch.nn.Module, camera_hw: tuple[int, int], te_hw: tuple[int, int] | None) -> dict:
    """Saved-tensor bytes of one forward + losses at batch 1 under CPU autocast bf16, by region and by dtype."""
    enc, dec = module.bev_encoder, module.decoder
    regions = {"bev.pool": enc, "bev.backbone": enc.backbone, "bev.lift": enc.lift,
               "pixel_decoder": dec.pixel_decoder, "transformer_decoder": dec.decoder, "topology_head": dec.topology}
    if module.te_branch is not None:
        regions["te_branch"] = module.te_branch
    with SavedTensorMeter(regions) as meter, torch.autocast("cpu", dtype=torch.bfloat16):
        module.compute_losses(paper_batch(camera_hw, te_hw))
    return {"by_region": dict(meter.by_region), "by_dtype": dict(meter.by_dtype)}


def extrapolate(small: list[dict], camera_hw: tuple[int, int] = CAMERA_HW,
                te_hw: tuple[int, int] = TE_HW) -> dict[str, float]:
    """Each region's bytes at ``camera_hw`` / ``te_hw`` (default: the paper's): linear in its images' pixels through
    the two small sizes (regions without images: the mean of the two, which agree)."""
    sizes = {"camera": [h * w for h, w in SMALL["camera"]], "te": [h * w for h, w in SMALL["te"]]}
    real = {"camera": camera_hw[0] * camera_hw[1], "te": te_hw[0] * te_hw[1]}
    out = {}
    for region in set(small[0]["by_region"]) | set(small[1]["by_region"]):
        a, b = (s["by_region"].get(region, 0) for s in small)
        kind = IMAGE_REGIONS.get(region)
        if kind is None:
            out[region] = (a + b) / 2
        else:
            slope = (b - a) / (sizes[kind][1] - sizes[kind][0])
            out[region] = a + slope * (real[kind] - sizes[kind][0])
    return out


def parameter_bytes(module: torch.nn.Module) -> dict[str, float]:
    """fp32 weights, gradients and AdamW's exp_avg / exp_avg_sq of every trainable parameter."""
    n = sum(p.numel() for p in module.parameters() if p.requires_grad)
    return {"weights": 4.0 * n, "gradients": 4.0 * n, "adamw_moments": 8.0 * n, "parameters": float(n)}


def model(te: bool, batch: int) -> dict:
    module = paper_module(te)
    small = [saved_bytes(module, cam, te_hw if te else None) for cam, te_hw in zip(SMALL["camera"], SMALL["te"])]
    per_sample = extrapolate(small)
    params = parameter_bytes(module)
    activations = batch * sum(per_sample.values())
    peak = activations + params["weights"] + params["gradients"] + params["adamw_moments"]
    return {"te": te, "batch": batch, "per_sample_bytes": per_sample, "params": params,
            "activations_bytes": activations, "peak_bytes": peak, "dtypes_small": small[1]["by_dtype"],
            "small": small}


def check() -> int:
    """The linear extrapolation tested: TE on, the two small sizes and a third with four times the larger one's
    pixels, measured in one process (the models' runs beside it would exceed this machine's 24 GB)."""
    module = paper_module(True)
    small = [saved_bytes(module, cam, te_hw) for cam, te_hw in zip(SMALL["camera"], SMALL["te"])]
    camera_hw, te_hw = (256, 384), (384, 256)
    measured = saved_bytes(module, camera_hw, te_hw)["by_region"]
    predicted = extrapolate(small, camera_hw, te_hw)
    for region, value in sorted(measured.items(), key=lambda kv: -kv[1]):
        print(f"  at {camera_hw[0]} x {camera_hw[1]} (TE {te_hw[0]} x {te_hw[1]}): {region:20s} measured "
              f"{value / GIB:6.3f} GiB, linear prediction {predicted.get(region, 0) / GIB:6.3f} GiB")
    print(RESULT_TAG + json.dumps({"check": {"measured": measured, "predicted": predicted}}))
    return 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--batch", type=int, default=8, help="samples on one GPU (the one-GPU recipe's global 8)")
    parser.add_argument("--budget-gib", type=float, default=72.0)
    parser.add_argument("--check", action="store_true",
                        help="instead: measure at a third, 4x larger size and print the linear prediction there")
    args = parser.parse_args()
    if args.check:
        return check()
    results = {}
    for te in (True, False):
        result = model(te, args.batch)
        results["te_on" if te else "te_off"] = result
        print(f"recipe=paper, TE {'on' if te else 'off'}: {result['params']['parameters'] / 1e6:.1f} M parameters")
        print(f"  {'module':22s} {'GiB / sample':>13s} {f'GiB at batch {args.batch}':>16s}")
        for region, value in sorted(result["per_sample_bytes"].items(), key=lambda kv: -kv[1]):
            print(f"  {region:22s} {value / GIB:13.2f} {value * args.batch / GIB:16.2f}")
        for name in ("weights", "gradients", "adamw_moments"):
            print(f"  {name:22s} {'':13s} {result['params'][name] / GIB:16.2f}")
        verdict = "within" if result["peak_bytes"] / GIB <= args.budget_gib else "OVER"
        print(f"  modelled peak {result['peak_bytes'] / GIB:.1f} GiB at batch {args.batch}: {verdict} the "
              f"{args.budget_gib:g} GiB budget (before backward transients and fragmentation)")
    print(RESULT_TAG + json.dumps(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
