"""The TE branch: DAB-DETR detector with DN queries on / off, matcher, L_t / L_lt targets and losses."""

from __future__ import annotations

import pytest
import torch

from topomask.model.te import TeBranch, TeTargets
from topomask.model.te.backbone import TeBackbone
from topomask.model.te.criterion import TeCriterion, TeMatcher
from topomask.model.te.detector import TeDetector
from topomask.model.te.dn import DnSettings, make_dn_queries

QUERIES, HIDDEN = 8, 32


def branch(dn: bool, seed: int = 0) -> TeBranch:
    torch.manual_seed(seed)
    detector = TeDetector(TeBackbone("small", channels=(8, 16)), hidden_dim=HIDDEN, num_queries=QUERIES,
                          encoder_layers=1, decoder_layers=2, n_heads=4, ffn_dim=32, dn=DnSettings(enabled=dn))
    return TeBranch(detector, lane_dim=16, proj_dim=8)


def targets() -> list[TeTargets]:
    return [TeTargets(torch.tensor([[0.3, 0.2, 0.05, 0.1], [0.7, 0.4, 0.1, 0.05]]), torch.tensor([2, 7]),
                      torch.tensor([[1.0, 0.0], [0.0, 0.0], [0.0, 1.0]])),
            TeTargets(torch.zeros(0, 4), torch.zeros(0, dtype=torch.int64), torch.zeros(2, 0))]


def lane_matchings(layers: int) -> list[list[tuple[torch.Tensor, torch.Tensor]]]:
    one = [(torch.tensor([0, 2, 4]), torch.tensor([2, 0, 1])), (torch.tensor([1, 3]), torch.tensor([0, 1]))]
    return [one] * layers


@pytest.mark.parametrize("dn", [False, True])
def test_branch_trains_with_dn_on_and_off(dn: bool) -> None:
    model = branch(dn).train()
    images, lanes = torch.rand(2, 3, 64, 64), [torch.randn(2, 5, 16)] * 3
    out = model(images, lanes, targets())
    assert out["pred_logits"].shape == (2, QUERIES, 13) and out["pred_boxes"].shape == (2, QUERIES, 4)
    assert ("dn" in out) == dn
    losses = model.criterion(out, targets(), lane_matchings(3))
    assert any(k.startswith("loss_te_dn_") for k in losses) == dn
    assert {"loss_te_cls", "loss_te_bbox", "loss_te_giou", "loss_lcte", "loss_lcte_1"} <= set(losses)
    total = torch.stack(list(losses.values())).sum()
    assert torch.isfinite(total)
    total.backward()
    assert model.detector.refpoint_embed.weight.grad.abs().sum() > 0
    assert model.lcte_head.classifier.layers[-1].weight.grad.abs().sum() > 0


def test_dn_queries_never_reach_the_matching_queries() -> None:
    """The attention mask blocks the DN groups from the matching queries: their outputs are the same as with DN
    off (the same weights), and only ``out["dn"]`` holds the DN predictions."""
    with_dn, without = branch(True).train(), branch(False).train()
    without.load_state_dict(with_dn.state_dict())
    images, lanes = torch.rand(2, 3, 64, 64), [torch.randn(2, 5, 16)]
    a, b = with_dn(images, lanes, targets()), without(images, lanes, targets())
    assert a["dn"]["pred_logits"].shape[1] == 5 * 2  # 5 groups x the batch's most GT boxes
    for key in ("pred_logits", "pred_boxes", "queries"):
        torch.testing.assert_close(a[key], b[key], rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(a["pred_lcte"][0], b["pred_lcte"][0], rtol=1e-5, atol=1e-5)
    assert "dn" not in with_dn.eval()(images, lanes, targets())


def test_dn_attention_mask_separates_groups_and_hides_them_from_matching_queries() -> None:
    dn = make_dn_queries([torch.tensor([1, 2]), torch.tensor([3])], [torch.rand(2, 4), torch.rand(1, 4)],
                         num_queries=4, num_classes=13, settings=DnSettings(groups=3))
    assert dn.labels.shape == (2, 6) and dn.valid.tolist() == [[True, True] * 3, [True, False] * 3]
    blocked = dn.blocked
    assert blocked.shape == (10, 10)
    assert blocked[6:, :6].all() and not blocked[6:, 6:].any()  # matching queries see only themselves
    assert not blocked[:6, 6:].any()  # DN queries see the matching ones
    for g in range(3):
        own = slice(2 * g, 2 * g + 2)
        assert not blocked[own, own].any()
        assert blocked[own, :6].sum() == 2 * 4  # every other group blocked
    assert make_dn_queries([torch.zeros(0, dtype=torch.int64)], [torch.zeros(0, 4)], 4, 13, DnSettings()) is None


def test_matcher_assigns_each_gt_box_to_the_query_that_predicts_it() -> None:
    boxes = torch.tensor([[[0.5, 0.5, 0.2, 0.2], [0.3, 0.2, 0.05, 0.1], [0.9, 0.9, 0.1, 0.1], [0.7, 0.4, 0.1, 0.05]]])
    logits = torch.full((1, 4, 13), -5.0)
    logits[0, 1, 2] = logits[0, 3, 7] = 5.0
    src, tgt = TeMatcher()(logits, boxes, targets()[:1])[0]
    assert dict(zip(src.tolist(), tgt.tolist())) == {1: 0, 3: 1}


def test_lcte_target_is_the_gt_matrix_at_matched_pairs_and_zero_elsewhere() -> None:
    lcte = torch.tensor([[1.0, 0.0], [0.0, 0.0], [0.0, 1.0]])
    target = TeCriterion.lcte_targets(5, 4, lcte, (torch.tensor([4, 0, 2]), torch.tensor([0, 1, 2])),
                                      (torch.tensor([3, 1]), torch.tensor([0, 1])))
    expected = torch.zeros(5, 4)
    expected[4, 3] = 1.0  # GT lane 0 (query 4) is controlled by GT TE 0 (query 3)
    expected[2, 1] = 1.0  # GT lane 2 (query 2) by GT TE 1 (query 1)
    assert torch.equal(target, expected)


def test_detection_loss_vanishes_for_perfect_boxes_and_grows_with_the_error() -> None:
    criterion = TeCriterion()
    tgt = targets()[:1]
    boxes = torch.tensor([[[0.3, 0.2, 0.05, 0.1], [0.7, 0.4, 0.1, 0.05]]])
    logits = torch.full((1, 2, 13), -9.0)
    logits[0, 0, 2] = logits[0, 1, 7] = 9.0
    indices = criterion.matcher(logits, boxes, tgt)
    perfect = criterion._detection({"pred_logits": logits, "pred_boxes": boxes}, tgt, indices, 2.0)
    assert float(perfect["loss_te_bbox"]) == pytest.approx(0.0, abs=1e-6)
    assert float(perfect["loss_te_giou"]) == pytest.approx(0.0, abs=1e-6)
    assert float(perfect["loss_te_cls"]) < 1e-4
    shifted = criterion._detection({"pred_logits": logits, "pred_boxes": boxes + 0.02}, tgt, indices, 2.0)
    assert float(shifted["loss_te_bbox"]) == pytest.approx(5.0 * 0.02 * 8 / 2, rel=1e-4)  # λ 5, L1 sum / boxes
    assert float(shifted["loss_te_giou"]) > 0.1


def test_empty_batch_has_finite_zero_box_losses() -> None:
    model = branch(True).train()
    empty = [targets()[1], targets()[1]]
    out = model(torch.rand(2, 3, 64, 64), [torch.randn(2, 4, 16)], empty)
    losses = model.criterion(out, empty, [[(torch.zeros(0, dtype=torch.int64),) * 2] * 2])
    assert float(losses["loss_te_bbox"]) == 0.0 and float(losses["loss_lcte"]) >= 0.0
    assert all(torch.isfinite(v) for v in losses.values())
