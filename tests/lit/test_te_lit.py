"""The TE branch inside the LightningModule, the data module and the predictions; te=off changes nothing."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from omegaconf import OmegaConf

from tests.lit.builders import random_batch, tiny_config, write_frames
from topomask.harness.resolvers import CONF_DIR
from topomask.lit.datamodule import OpenLaneV2DataModule, collate
from topomask.lit.factory import module_from_config
from topomask.lit.module import raw_frame_outputs
from topomask.lit.predictions import decode_options, frame_predictions
from topomask.model.bev import IMAGE_PREPROCESS
from topomask.model.te import boxes_to_pixels

BOXES = [np.array([[40.0, 10.0], [46.0, 22.0]], np.float32), np.array([[60.0, 30.0], [70.0, 38.0]], np.float32)]
LCTE = np.array([[1, 0], [0, 0], [0, 1]], np.int8)


def te_config(name: str) -> dict:
    return OmegaConf.to_container(OmegaConf.load(CONF_DIR / "te" / f"{name}.yaml"))


def seeded_module(cfg: dict):
    torch.manual_seed(0)
    return module_from_config(cfg)


def test_te_off_builds_exactly_the_lane_only_module_and_loss() -> None:
    """te=off (and no te group at all, the lane-only construction path) give the same parameters (names, shapes,
    values after seeding), the same RNG state after construction, the same outputs and the same loss."""
    lane_only = seeded_module(tiny_config())
    rng_lane = torch.get_rng_state()
    off = seeded_module({**tiny_config(), "te": te_config("off")})
    assert torch.equal(rng_lane, torch.get_rng_state())
    assert off.te_branch is None and not any(name.startswith("te.") for name in off.state_dict())
    a, b = lane_only.state_dict(), off.state_dict()
    assert list(a) == list(b)
    assert all(torch.equal(a[k], b[k]) for k in a)
    batch = random_batch(2, use_lidar=False)
    torch.manual_seed(1)
    out_a, loss_a = lane_only.compute_losses(batch)
    torch.manual_seed(1)
    out_b, loss_b = off.compute_losses(batch)
    assert list(loss_a) == list(loss_b) and all(torch.equal(loss_a[k], loss_b[k]) for k in loss_a)
    assert "te" not in out_b
    raw_a, raw_b = raw_frame_outputs(out_a, batch["keys"]), raw_frame_outputs(out_b, batch["keys"])
    for key in raw_a:
        assert list(raw_a[key]) == list(raw_b[key]) and all(torch.equal(raw_a[key][f], raw_b[key][f])
                                                            for f in raw_a[key])


def frames_with_traffic_elements(root, with_te: bool = True) -> dict:
    frames = write_frames(root, 2, lidar=False)
    for frame in frames.values():
        if with_te:
            frame["annotation"]["traffic_element"] = [
                {"id": 100, "category": 1, "attribute": 1, "points": BOXES[0]},
                {"id": 101, "category": 2, "attribute": 5, "points": BOXES[1]}]
            frame["annotation"]["topology_lcte"] = LCTE
        else:
            del frame["annotation"]["traffic_element"], frame["annotation"]["topology_lcte"]
    return frames


def te_batch(tmp_path, module, with_te: bool = True) -> dict:
    frames = frames_with_traffic_elements(tmp_path, with_te)
    dm = OpenLaneV2DataModule(frames, frames, tmp_path, module.bev_encoder.grid, IMAGE_PREPROCESS["tiny"],
                              batch_size=2, traffic_elements=True)
    dm.setup("fit")
    return collate([dm.datasets["train"][i] for i in range(2)])


def test_data_module_loads_front_image_and_normalised_te_targets(tmp_path) -> None:
    module = seeded_module({**tiny_config(), "te": te_config("on")})
    batch = te_batch(tmp_path, module)
    assert tuple(batch["te_images"].shape) == (2, 3, 128, 128)  # the 97 x 128 front image, uncropped, padded
    assert batch["te_sizes"].tolist() == [[97, 128]] * 2
    target = batch["te_targets"][0]
    assert target.labels.tolist() == [1, 5] and torch.equal(target.lcte, torch.as_tensor(LCTE, dtype=torch.float32))
    np.testing.assert_allclose(boxes_to_pixels(target.boxes.double().numpy(), 97, 128), np.stack(BOXES), atol=1e-4)
    assert len(batch["targets"][0]) == target.lcte.shape[0]
    empty = te_batch(tmp_path / "none", module, with_te=False)["te_targets"][0]
    assert len(empty) == 0 and empty.lcte.shape == (3, 0)


def test_te_on_trains_and_predicts_traffic_elements_with_lane_rows(tmp_path) -> None:
    module = seeded_module({**tiny_config(), "te": te_config("on")})
    batch = te_batch(tmp_path, module)
    module.train()
    _, losses = module.compute_losses(batch)
    te_terms = [k for k in losses if k.startswith(("loss_te_", "loss_lcte"))]
    assert {"loss_te_cls", "loss_te_bbox", "loss_te_giou", "loss_te_dn_cls", "loss_lcte"} <= set(te_terms)
    lane_total = sum(v for k, v in losses.items() if k != "loss" and k not in te_terms)
    te_total = sum(losses[k] for k in te_terms)
    assert float(losses["loss"]) == pytest.approx(float(lane_total + te_total), rel=1e-5)
    losses["loss"].backward()
    assert module.te.detector.backbone.body[0][0].weight.grad is not None
    module.eval()
    with torch.no_grad():
        raw = raw_frame_outputs(module(batch), batch["keys"], top_k=None, te_top_k=5)
    frame = {k: v.numpy() for k, v in raw[batch["keys"][0]].items()}
    assert frame["te_boxes"].shape == (5, 4) and frame["lcte"].shape == (len(frame["scores"]), 5)
    assert np.all(np.diff(frame["te_scores"]) <= 0)
    options, _, _ = decode_options({})
    pred = frame_predictions(frame, module.bev_encoder.grid, "bezier", options, min_score=0.0)
    elements = pred["traffic_element"]
    assert len(elements) == 5 and pred["topology_lcte"].shape == (len(pred["lane_centerline"]), 5)
    ids = [lane["id"] for lane in pred["lane_centerline"]] + [te["id"] for te in elements]
    assert len(set(ids)) == len(ids)
    for k, te in enumerate(elements):
        assert te["attribute"] == int(frame["te_labels"][k]) and te["category"] == (1 if te["attribute"] <= 3 else 2)
        np.testing.assert_allclose(te["points"], boxes_to_pixels(frame["te_boxes"][k:k + 1], 97, 128)[0], rtol=1e-6)
    lanes = [lane["id"] for lane in pred["lane_centerline"]]
    np.testing.assert_allclose(pred["topology_lcte"], frame["lcte"][lanes].clip(0, 1))


def test_lane_only_predictions_keep_no_traffic_elements() -> None:
    module = seeded_module(tiny_config()).eval()
    batch = random_batch(1, use_lidar=False)
    with torch.no_grad():
        raw = raw_frame_outputs(module(batch), batch["keys"])
    frame = {k: v.numpy() for k, v in raw[batch["keys"][0]].items()}
    pred = frame_predictions(frame, module.bev_encoder.grid, "bezier", decode_options({})[0])
    assert pred["traffic_element"] == [] and pred["topology_lcte"].shape == (len(pred["lane_centerline"]), 0)


def test_te_on_needs_te_images_in_the_batch() -> None:
    module = seeded_module({**tiny_config(), "te": te_config("on")})
    with pytest.raises(KeyError, match="traffic_elements=True"):
        module(random_batch(1, use_lidar=False))


def test_unknown_te_size_is_refused() -> None:
    with pytest.raises(ValueError, match=r"te\.size='huge'"):
        module_from_config({**tiny_config(), "te": {**te_config("on"), "size": "huge"}})


def test_augmented_te_image_gets_the_lane_front_image_distortion_and_leaves_lane_samples_alone(tmp_path) -> None:
    from topomask.lit.datamodule import OpenLaneV2Dataset, collate
    from topomask.lit.photometric import PhotometricAugment, augment_batch
    from topomask.model.bev.presets import TINY_GRID

    frames = frames_with_traffic_elements(tmp_path)
    pre = IMAGE_PREPROCESS["tiny"]
    kwargs = dict(augment=PhotometricAugment(), augment_seed=3)
    on = OpenLaneV2Dataset(frames, tmp_path, TINY_GRID, pre, traffic_elements=True, **kwargs)
    off = OpenLaneV2Dataset(frames, tmp_path, TINY_GRID, pre, **kwargs)
    plain = OpenLaneV2Dataset(frames, tmp_path, TINY_GRID, pre, traffic_elements=True)
    for item in ((0, 0), (1, 1), (4, 0)):
        a, b = augment_batch(collate([on[item]])), augment_batch(collate([off[item]]))
        assert torch.equal(a["images"], b["images"])  # the lane images' augmentation draws are untouched
        width, height = pre.content_size(pre.front_camera, 97, 128)
        crop = pre.crop_top(pre.front_camera)
        te, lane_front = a["te_images"][0], a["images"][0, 0]
        # the tiny front image is not resized: the lane input's window is rows crop.. of the TE input
        torch.testing.assert_close(te[:, crop:crop + height, :width], lane_front[:, :height, :width],
                                   rtol=0, atol=1e-6)
        assert te.dtype == torch.float32 and not torch.equal(te, plain[item]["te_image"].float() / 255)
        assert float(te[:, :, 97:].abs().max()) == 0.0  # padding stays zero


def test_default_composed_config_builds_the_lane_only_module_and_te_on_adds_the_branch() -> None:
    """The default run config (te=off) through the harness's stack equals the lane-only construction path
    (a config without any ``te`` node), parameter for parameter after the same seed; ``te=on`` adds only ``te.*``."""
    from hydra.utils import instantiate

    from tests.lit.test_factory import composed
    from topomask.harness import stack

    cfg = composed()
    assert cfg.te.enabled is False
    torch.manual_seed(0)
    default = stack.module(cfg)
    lane_only = OmegaConf.to_container(cfg, resolve=True)
    del lane_only["te"]
    torch.manual_seed(0)
    reference = module_from_config(lane_only, bev_encoder=instantiate(cfg.bev))
    a, b = default.state_dict(), reference.state_dict()
    assert default.te_branch is None and list(a) == list(b) and all(torch.equal(a[k], b[k]) for k in a)
    with_te = stack.module(composed("te=on")).state_dict()
    assert [k for k in with_te if not k.startswith("te.")] == list(a)
    assert any(k.startswith("te.detector.backbone.") for k in with_te)
