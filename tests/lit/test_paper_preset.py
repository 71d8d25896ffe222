"""model=paper with bev=paper: the paper's exact hyper-parameters, one forward/backward at batch 1 on CPU.

Small images (7 x 64 x 96) keep the ResNet-50 cheap; the BEV grid, decoder and loss are the paper's
(200 x 104 x 20 grid, 200 queries, hidden 256, 6 + 10 layers, 12544 sampled points).

The step also holds the host-sync budget (:class:`topomask.lit.host_syncs.HostSyncCounter`: the calls and operators
that would make a GPU step wait for the device). Counted on 2026-12-24 at 1edf959: 46 calls (11 ``.cpu()`` and 13
``.numpy()``, the Hungarian matcher's per matching; 17 ``torch.tensor(..., device=)``, 16 of them the deformable
attention's level sizes, one per call; 3 ``bool()``, 2 ``.to("cpu")``) and 5 operators (4 ``_local_scalar_dense``,
1 ``nonzero``). The level sizes are now made once for every layer: 34 calls. The batch carries the rig digests its
loader computes on the host (``batch["rigs"]``), so the pooling-table lookup no longer copies each sample's
calibration to the host (2 ``.to("cpu")`` and 2 ``.numpy()`` fewer): 30 calls, the Hungarian matcher's 11 ``.cpu()``
and 11 ``.numpy()`` among them, one each per matching whatever the batch (``tests/lit/test_host_syncs.py``).
:data:`MAX_SYNC_CALLS` and :data:`MAX_SYNC_OPS` are the counts: a change that adds a sync fails here, and one that
removes syncs lowers them.
"""

from __future__ import annotations

import pytest
import torch
from omegaconf import OmegaConf

from tests.lit.builders import camera_rig
from topomask.harness.resolvers import CONF_DIR
from topomask.lit.factory import module_from_config
from topomask.lit.host_syncs import HostSyncCounter
from topomask.model.bev import rig_digest
from topomask.model.targets import LaneTargets
from topomask.raster import BevGrid, build_targets

MAX_SYNC_CALLS = 30
MAX_SYNC_OPS = 5


def load(group: str, name: str) -> dict:
    return OmegaConf.to_container(OmegaConf.load(CONF_DIR / group / f"{name}.yaml"))


@pytest.mark.slow
def test_paper_preset_hyper_parameters_and_one_step() -> None:
    torch.manual_seed(0)
    cfg = {"model": load("model", "paper"), "attention": load("attention", "bda"), "matcher": load("matcher", "ml1m"),
           "heads": load("heads", "default"), "bev": {"preset": "paper", "overrides": {"weights": None}},
           "sensor": {"use_lidar": False}}  # weights=None: the preset's ImageNet file needs a network
    module = module_from_config(cfg)
    decoder, criterion = module.decoder, module.criterion
    assert module.bev_encoder.grid == BevGrid.paper()
    assert decoder.decoder.query_feat.num_embeddings == 200 and decoder.decoder.query_feat.embedding_dim == 256
    assert len(decoder.pixel_decoder.layers) == 6 and len(decoder.decoder.layers) == 10
    assert decoder.pixel_decoder.num_levels == 3
    m = criterion.matcher
    assert (m.cost_class, m.cost_mask, m.cost_dice, m.cost_bezier, m.num_points) == (2.0, 5.0, 5.0, 5.0, 12544)
    w = criterion.weights
    assert (w.cls, w.mask, w.dice, w.bezier, w.offset, w.height) == (2.0, 5.0, 5.0, 5.0, 20.0, 50.0)
    assert float(criterion.class_weight[-1]) == pytest.approx(0.1)
    o = module.optim
    assert (o.lr, o.weight_decay, o.encoder_lr_mult, o.warmup_steps, o.poly_power) == (3e-4, 1e-2, 0.1, 1000, 0.9)

    line = torch.stack([torch.linspace(-45, 45, 30), torch.full((30,), 1.5), torch.zeros(30)], 1).double().numpy()
    targets = LaneTargets.from_frame_targets(build_targets([line], BevGrid.paper()), torch.zeros(1, 1).numpy())
    intrinsics, cam_to_ego = camera_rig(1, 7, (64, 96))
    batch = {"images": torch.rand(1, 7, 3, 64, 96), "intrinsics": intrinsics, "cam_to_ego": cam_to_ego,
             "lidar": None, "targets": [targets], "rigs": [rig_digest(intrinsics[0], cam_to_ego[0])]}
    with HostSyncCounter() as syncs:
        outputs, losses = module.compute_losses(batch)
        losses["loss"].backward()
    assert syncs.total_calls <= MAX_SYNC_CALLS and syncs.total_ops <= MAX_SYNC_OPS, syncs.summary()
    assert "Tensor.to" not in syncs.calls, syncs.summary()
    assert outputs["pred_masks"].shape == (1, 200, 200, 104)
    assert outputs["pred_offsets"].shape == (1, 200, 2, 200, 104)
    assert outputs["pred_beziers"].shape == (1, 200, 4, 3) and outputs["pred_topology"].shape == (1, 200, 200)
    assert len(outputs["aux_outputs"]) == 10
    assert torch.isfinite(losses["loss"])
    assert all(p.grad is not None for p in module.decoder.parameters())
    trunk = module.bev_encoder.backbone.body  # stem + layer1 frozen (frozen_stages=1), BatchNorm in eval mode
    assert trunk.conv1.weight.grad is None and not trunk.bn1.training
    assert all(p.grad is not None for p in trunk.layer2.parameters() if p.requires_grad)
