"""AdamW construction (parameter groups, fused vs multi-tensor) and the module's own gradient clipping."""

from __future__ import annotations

import copy

import pytest
import torch
from omegaconf import OmegaConf
from torch import nn

from tests.lit.builders import tiny_config
from topomask.harness.resolvers import CONF_DIR
from topomask.lit import optim
from topomask.lit.factory import module_from_config
from topomask.lit.module import TopoMaskModule
from topomask.lit.optim import OptimSettings, build_optimizer
from topomask.model.bev import build_encoder


class ToyEncoder(nn.Module):
    """The submodule layout of ``BevEncoder`` the groups are keyed on: ``backbone.body``, ``backbone.fpn``,
    ``neck`` and a randomly initialised head."""

    def __init__(self) -> None:
        super().__init__()
        self.backbone = nn.ModuleDict({"body": nn.Linear(6, 8), "fpn": nn.Linear(8, 8)})
        self.lift = nn.Linear(8, 8)
        self.neck = nn.Linear(8, 4)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        hidden = self.backbone["fpn"](self.backbone["body"](x).relu())
        return self.neck(self.lift(hidden).relu())


def _nets() -> tuple[nn.Module, nn.Module]:
    torch.manual_seed(0)
    return ToyEncoder(), nn.Linear(4, 2)


def test_fused_and_foreach_adamw_give_the_same_update() -> None:
    settings = OptimSettings(lr=1e-2, encoder_lr_mult=0.1)
    results = []
    for fused in (True, False):
        encoder, decoder = _nets()
        opt = build_optimizer(encoder, decoder, settings, fused=fused)
        assert bool(opt.defaults["fused"]) is fused
        assert [g["name"] for g in opt.param_groups] == list(optim.GROUP_NAMES)
        gen = torch.Generator().manual_seed(1)
        for _ in range(5):
            x = torch.randn(16, 6, generator=gen)
            loss = decoder(encoder(x)).pow(2).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
        results.append(torch.cat([p.detach().flatten() for p in [*encoder.parameters(), *decoder.parameters()]]))
    torch.testing.assert_close(results[0], results[1], rtol=1e-5, atol=1e-7)


def _group_of(groups: list[dict]) -> dict[int, list[str]]:
    """Parameter id -> the names of every group that holds it."""
    owners: dict[int, list[str]] = {}
    for group in groups:
        for p in group["params"]:
            owners.setdefault(id(p), []).append(group["name"])
    return owners


def test_only_the_pv_trunk_and_the_bev_neck_train_at_a_tenth_of_the_lr() -> None:
    """Paper: "The learning rates for both the PV and BEV backbones were scaled by 0.1"; the FPN, the depth head,
    the LiDAR encoder and the collapse conv are randomly initialised and train at the base lr."""
    settings = OptimSettings(lr=3e-4, encoder_lr_mult=0.1)
    encoder, decoder = build_encoder("tiny", use_lidar=True), nn.Linear(4, 2)
    groups = optim.parameter_groups(encoder, decoder, settings)
    assert [g["name"] for g in groups] == list(optim.GROUP_NAMES)
    lr = {g["name"]: g["lr"] for g in groups}
    assert lr == pytest.approx({"decoder": 3e-4, "pv_backbone": 3e-5, "bev_backbone": 3e-5, "encoder_other": 3e-4})
    owners = _group_of(groups)
    everything = [*encoder.parameters(), *decoder.parameters()]
    assert len(owners) == len(everything) and all(len(owners[id(p)]) == 1 for p in everything)
    expected = {"pv_backbone": [encoder.backbone.body], "bev_backbone": [encoder.neck], "decoder": [decoder],
                "encoder_other": [encoder.backbone.fpn, encoder.lift, encoder.lidar, encoder.collapse]}
    for name, modules in expected.items():
        for module in modules:
            assert {owners[id(p)][0] for p in module.parameters()} == {name}, type(module).__name__


def test_module_optimiser_covers_every_parameter_once() -> None:
    module = module_from_config(tiny_config(cameras=2, lidar=True))
    optimizer = module.configure_optimizers()["optimizer"]
    owners = _group_of(optimizer.param_groups)
    params = [p for p in module.parameters() if p.requires_grad]
    assert len(owners) == len(params) and all(len(owners[id(p)]) == 1 for p in params)
    lr = {g["name"]: g["initial_lr"] for g in optimizer.param_groups}  # before the scheduler's warm-up factor
    base, mult = module.optim.lr, module.optim.encoder_lr_mult
    assert lr == pytest.approx({"decoder": base, "pv_backbone": mult * base, "bev_backbone": mult * base,
                                "encoder_other": base})
    assert {owners[id(p)][0] for p in module.criterion.parameters()} <= {"decoder"}


def test_encoder_without_the_backbone_layout_fails_clearly() -> None:
    with pytest.raises(ValueError, match=r"submodule 'backbone\.body' \(pv_backbone\)"):
        optim.parameter_groups(nn.Linear(2, 2), nn.Linear(2, 2), OptimSettings())


def test_module_clips_gradient_norm_and_value_without_the_precision_plugin() -> None:
    module = module_from_config(tiny_config(cameras=2))
    assert isinstance(module, TopoMaskModule)
    for algorithm, check in (("norm", lambda g: torch.linalg.vector_norm(g) <= 0.5 + 1e-6),
                             ("value", lambda g: g.abs().max() <= 0.01 + 1e-9)):
        for p in module.parameters():
            p.grad = torch.full_like(p, 3.0)
        before = copy.deepcopy([p.grad for p in module.parameters()])
        module.configure_gradient_clipping(None, 0.5 if algorithm == "norm" else 0.01, algorithm)
        grads = torch.cat([p.grad.flatten() for p in module.parameters()])
        assert check(grads) and not torch.equal(grads, torch.cat([g.flatten() for g in before]))


def test_the_traffic_element_branch_trains_at_its_own_multiple_of_the_base_rate() -> None:
    """``te.lr_mult`` scales the detector (its backbone keeps ``backbone_lr_mult`` on top); the lane-TE topology head
    stays at the base rate, as the lane-lane one; 1 puts the detector at the lane rate."""
    te_on = OmegaConf.to_container(OmegaConf.load(CONF_DIR / "te" / "on.yaml"))
    rates = {}
    for lr_mult in (1.0, 0.25):
        cfg = {**tiny_config(cameras=2, lidar=False), "te": {**te_on, "lr_mult": lr_mult}}
        optimizer = module_from_config(cfg).configure_optimizers()["optimizer"]
        rates[lr_mult] = {g["name"]: g["initial_lr"] for g in optimizer.param_groups}
    base = rates[1.0]["decoder"]
    assert rates[1.0]["te"] == pytest.approx(base) and rates[1.0]["te_backbone"] == pytest.approx(0.1 * base)
    assert rates[0.25]["te"] == pytest.approx(0.25 * base)
    assert rates[0.25]["te_backbone"] == pytest.approx(0.025 * base)
    assert rates[1.0]["te_topology"] == rates[0.25]["te_topology"] == pytest.approx(base)
    assert {k: v for k, v in rates[0.25].items() if not k.startswith("te")} == {
        k: v for k, v in rates[1.0].items() if not k.startswith("te")}
