"""Hungarian matcher: costs match their definitions, assignment matches brute force, batching is exact."""

from __future__ import annotations

import itertools

import pytest
import torch
import torch.nn.functional as F

from topomask.model.matcher import build_matcher, dice_cost, sigmoid_ce_cost
from topomask.model.targets import LaneTargets, point_sample

H, W, Q = 12, 8, 5


def random_targets(num: int, gen: torch.Generator) -> LaneTargets:
    return LaneTargets(
        labels=torch.randint(0, 4, (num,), generator=gen),
        masks=(torch.rand(num, H, W, generator=gen) > 0.7).float(),
        offsets=torch.randn(num, 2, H, W, generator=gen),
        heights=torch.rand(num, H, W, generator=gen),
        fg=torch.rand(num, H, W, generator=gen) > 0.5,
        beziers=torch.rand(num, 4, 3, generator=gen),
        topology=(torch.rand(num, num, generator=gen) > 0.6).float(),
    )


def random_outputs(batch: int, gen: torch.Generator) -> dict[str, torch.Tensor]:
    return {
        "pred_logits": torch.randn(batch, Q, 5, generator=gen),
        "pred_masks": torch.randn(batch, Q, H, W, generator=gen) * 3,
        "pred_beziers": torch.rand(batch, Q, 4, 3, generator=gen),
    }


def reference_cost(outputs: dict, target: LaneTargets, b: int, points: torch.Tensor, kind: str) -> torch.Tensor:
    """The matching cost written pair by pair from the paper's definitions."""
    cost = torch.zeros(Q, len(target))
    for q in range(Q):
        m = point_sample(outputs["pred_masks"][b, q][None, None], points)[0, 0]
        for t in range(len(target)):
            g = point_sample(target.masks[t][None, None], points)[0, 0]
            c_cls = -outputs["pred_logits"][b, q].softmax(-1)[target.labels[t]]
            c_bce = F.binary_cross_entropy_with_logits(m, g)
            p = m.sigmoid()
            c_dice = 1 - (2 * (p * g).sum() + 1) / (p.sum() + g.sum() + 1)
            c_reg = (outputs["pred_beziers"][b, q] - target.beziers[t]).abs().sum()
            cost[q, t] = 2 * c_cls + 5 * c_bce + 5 * c_dice + (5 * c_reg if kind == "ml1m" else 0)
    return cost


@pytest.mark.parametrize("kind", ["mm", "ml1m"])
def test_costs_match_definitions(kind: str) -> None:
    gen = torch.Generator().manual_seed(1)
    targets = [random_targets(3, gen), random_targets(2, gen)]
    outputs = random_outputs(2, gen)
    matcher = build_matcher(kind, num_points=64)
    costs = matcher.cost_matrices(outputs, targets, generator=torch.Generator().manual_seed(7))
    points = torch.rand(1, 64, 2, generator=torch.Generator().manual_seed(7))
    for b, target in enumerate(targets):
        assert costs[b].shape == (Q, len(target))
        torch.testing.assert_close(costs[b], reference_cost(outputs, target, b, points, kind), rtol=1e-5, atol=1e-5)


def test_pairwise_cost_helpers_against_loops() -> None:
    gen = torch.Generator().manual_seed(2)
    logits, targets = torch.randn(4, 10, generator=gen), (torch.rand(3, 10, generator=gen) > 0.5).float()
    bce, dice = sigmoid_ce_cost(logits, targets), dice_cost(logits, targets)
    for i, j in itertools.product(range(4), range(3)):
        torch.testing.assert_close(bce[i, j], F.binary_cross_entropy_with_logits(logits[i], targets[j]))
        p = logits[i].sigmoid()
        torch.testing.assert_close(dice[i, j], 1 - (2 * (p * targets[j]).sum() + 1) / (p.sum() + targets[j].sum() + 1))


@pytest.mark.parametrize("seed", range(8))
@pytest.mark.parametrize("kind", ["mm", "ml1m"])
def test_assignment_is_optimal_against_brute_force(seed: int, kind: str) -> None:
    gen = torch.Generator().manual_seed(100 + seed)
    sizes = [int(torch.randint(0, Q + 1, (1,), generator=gen)) for _ in range(3)]
    targets = [random_targets(n, gen) for n in sizes]
    outputs = random_outputs(3, gen)
    matcher = build_matcher(kind, num_points=32)
    costs = matcher.cost_matrices(outputs, targets, generator=torch.Generator().manual_seed(seed))
    indices = matcher(outputs, targets, generator=torch.Generator().manual_seed(seed))
    for cost, (rows, cols), n in zip(costs, indices, sizes):
        assert len(rows) == len(cols) == n
        assert len(set(rows.tolist())) == n and sorted(cols.tolist()) == list(range(n))
        got = float(cost[rows, cols].sum())
        best = min(float(cost[list(perm), list(range(n))].sum()) for perm in itertools.permutations(range(Q), n))
        assert got == pytest.approx(best, rel=1e-6, abs=1e-5)


def test_batched_matching_equals_per_image_matching() -> None:
    gen = torch.Generator().manual_seed(3)
    targets = [random_targets(n, gen) for n in (4, 1, 3)]
    outputs = random_outputs(3, gen)
    matcher = build_matcher("ml1m", num_points=48)
    batched = matcher(outputs, targets, generator=torch.Generator().manual_seed(5))
    for b in range(3):
        single = {k: v[b : b + 1] for k, v in outputs.items()}
        rows, cols = matcher(single, [targets[b]], generator=torch.Generator().manual_seed(5))[0]
        assert torch.equal(rows, batched[b][0]) and torch.equal(cols, batched[b][1])


def test_ml1m_without_bezier_head_is_a_clear_error() -> None:
    gen = torch.Generator().manual_seed(4)
    outputs = random_outputs(1, gen)
    del outputs["pred_beziers"]
    with pytest.raises(ValueError, match="no Bezier head"):
        build_matcher("ml1m")(outputs, [random_targets(2, gen)])


def test_unknown_matcher_kind() -> None:
    with pytest.raises(ValueError, match="'mm' or 'ml1m'"):
        build_matcher("l1")
