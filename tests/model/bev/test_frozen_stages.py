"""ResNetFPN's frozen stages and BatchNorm eval mode (mmdet's ``frozen_stages`` / ``norm_eval``, as TopoNet trains its
ResNet-50): frozen layers get no gradient and keep no activations, running statistics stay, the rest trains."""

from __future__ import annotations

import pytest
import torch

from topomask.lit.saved_tensors import SavedTensorMeter
from topomask.model.bev.backbone import ResNetFPN


def _saved(net: ResNetFPN, images: torch.Tensor) -> int:
    with SavedTensorMeter({"net": net}) as meter:
        net(images)
    return meter.total


def test_frozen_stem_and_layer1_with_norm_eval() -> None:
    torch.manual_seed(0)
    images = torch.rand(2, 3, 64, 96)
    full, frozen = ResNetFPN("resnet18", None, 32), ResNetFPN("resnet18", None, 32, frozen_stages=1, norm_eval=True)
    frozen.load_state_dict(full.state_dict())
    frozen.train()
    body = frozen.body
    assert not body.conv1.weight.requires_grad and not any(p.requires_grad for p in body.layer1.parameters())
    assert body.layer2[0].conv1.weight.requires_grad and not body.layer2[0].bn1.weight.requires_grad
    assert not body.bn1.training and not body.layer3[0].bn1.training and frozen.fpn.training
    stats = body.layer2[0].bn1.running_mean.clone()
    sum(v.sum() for v in frozen(images).values()).backward()
    assert torch.equal(body.layer2[0].bn1.running_mean, stats)  # eval-mode BatchNorm: statistics unchanged
    assert body.conv1.weight.grad is None and body.layer2[0].conv1.weight.grad is not None
    assert _saved(frozen, images) < 0.75 * _saved(full.train(), images)
    with pytest.raises(ValueError, match=r"frozen_stages must be in 0\.\.4"):
        ResNetFPN("resnet18", None, 32, frozen_stages=5)
