"""AdamW construction (fused vs multi-tensor) and the module's own gradient clipping."""

from __future__ import annotations

import copy

import torch
from torch import nn

from tests.lit.builders import tiny_config
from topomask.lit.factory import module_from_config
from topomask.lit.module import TopoMaskModule
from topomask.lit.optim import OptimSettings, build_optimizer


def _nets() -> tuple[nn.Module, nn.Module]:
    torch.manual_seed(0)
    return nn.Sequential(nn.Linear(6, 8), nn.ReLU(), nn.Linear(8, 4)), nn.Linear(4, 2)


def test_fused_and_foreach_adamw_give_the_same_update() -> None:
    settings = OptimSettings(lr=1e-2, encoder_lr_mult=0.1)
    results = []
    for fused in (True, False):
        encoder, decoder = _nets()
        opt = build_optimizer(encoder, decoder, settings, fused=fused)
        assert bool(opt.defaults["fused"]) is fused and [g["name"] for g in opt.param_groups] == ["decoder", "encoder"]
        gen = torch.Generator().manual_seed(1)
        for _ in range(5):
            x = torch.randn(16, 6, generator=gen)
            loss = decoder(encoder(x)).pow(2).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
        results.append(torch.cat([p.detach().flatten() for p in [*encoder.parameters(), *decoder.parameters()]]))
    torch.testing.assert_close(results[0], results[1], rtol=1e-5, atol=1e-7)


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
