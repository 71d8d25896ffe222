"""LightningModule of TopoMaskV3: BEV encoder + lane decoder, set criterion, AdamW + warm-up/poly schedule.

Batches come from :class:`topomask.lit.datamodule.OpenLaneV2DataModule` (see its ``collate`` for
the keys). ``predict_step`` returns the raw per-query outputs of every frame (the harness caches and
decodes them; :func:`raw_frame_outputs` documents the format); validation decodes those outputs and
scores them with :class:`topomask.lit.validation.ValidationScorer` when one is attached.
"""

from __future__ import annotations

from collections.abc import Callable, Hashable, Mapping
from typing import Any

import lightning.pytorch as pl
import torch
from torch import Tensor, nn

from topomask.lit.optim import OptimSettings, build_optimizer, build_scheduler, te_parameter_groups
from topomask.model.criterion import SetCriterion
from topomask.model.heads import NUM_DIRECTIONS
from topomask.model.te import TeBranch
from topomask.model.topomaskv3 import TopoMaskV3

RAW_FIELDS = ("scores", "labels", "class_probs", "masks", "offsets", "heights", "beziers", "topology", "query_index")


@torch.no_grad()
def raw_frame_outputs(outputs: Mapping[str, Any], keys: list[Hashable], top_k: int | None = None,
                      dense_dtype: torch.dtype = torch.float16,
                      te_top_k: int | None = None) -> dict[Hashable, dict[str, Tensor]]:
    """Per-frame raw network outputs of the final decoder layer, for decoding and caching.

    Queries are ranked by confidence (max quad-direction probability, no-object excluded) and the
    best ``top_k`` are kept (all when ``None``), in rank order. Per frame, ``K`` queries:

    * ``scores (K,)`` float32 confidence; ``labels (K,)`` int64 quad direction 0..3;
      ``class_probs (K, 5)`` float32 softmax including no-object; ``query_index (K,)`` int64;
    * ``masks (K, H, W)`` mask **probabilities** (sigmoid), ``dense_dtype``;
    * ``offsets (K, 2, H, W)`` pixels ``(dr, dc)`` and ``heights (K, H, W)`` normalised height, when
      those heads are on, ``dense_dtype``;
    * ``beziers (K, 4, 3)`` float32 normalised control points, when the Bezier head is on;
    * ``topology (K, K)`` float32 successor probabilities (sigmoid), row = predecessor;
    * with the TE branch (``outputs["te"]``), ``T`` TE queries ranked by confidence (max attribute probability,
      sigmoid) and the best ``te_top_k`` kept (all when ``None``): ``te_scores (T,)`` float32, ``te_labels (T,)``
      int64 attribute, ``te_boxes (T, 4)`` float32 normalised ``(cx, cy, w, h)`` of the front image
      (:mod:`topomask.model.te.image`), ``te_query_index (T,)`` int64, ``te_image_size (2,)`` int64 original
      front-image ``(width, height)`` in pixels, and ``lcte (K, T)`` float32 lane-TE probabilities (sigmoid), rows
      in the lanes' order above, columns in the TEs' order.
    """
    probs = outputs["pred_logits"].float().softmax(-1)
    scores, labels = probs[..., :NUM_DIRECTIONS].max(-1)
    frames: dict[Hashable, dict[str, Tensor]] = {}
    for b, key in enumerate(keys):
        order = scores[b].argsort(descending=True)
        if top_k is not None:
            order = order[:top_k]
        frame = {
            "scores": scores[b, order].cpu(),
            "labels": labels[b, order].cpu(),
            "class_probs": probs[b, order].cpu(),
            "query_index": order.cpu(),
            "masks": outputs["pred_masks"][b, order].float().sigmoid().to(dense_dtype).cpu(),
            "topology": outputs["pred_topology"][b][order][:, order].float().sigmoid().cpu(),
        }
        if "pred_offsets" in outputs:
            frame["offsets"] = outputs["pred_offsets"][b, order].to(dense_dtype).cpu()
        if "pred_heights" in outputs:
            frame["heights"] = outputs["pred_heights"][b, order].to(dense_dtype).cpu()
        if "pred_beziers" in outputs:
            frame["beziers"] = outputs["pred_beziers"][b, order].float().cpu()
        if "te" in outputs:
            frame.update(_te_frame_outputs(outputs["te"], b, order, te_top_k))
        frames[key] = frame
    return frames


def _te_frame_outputs(te: Mapping[str, Any], b: int, lane_order: Tensor, top_k: int | None) -> dict[str, Tensor]:
    """The TE fields of image ``b``'s raw outputs (see :func:`raw_frame_outputs`)."""
    scores, labels = te["pred_logits"][b].float().sigmoid().max(-1)
    order = scores.argsort(descending=True)
    if top_k is not None:
        order = order[:top_k]
    return {
        "te_scores": scores[order].cpu(),
        "te_labels": labels[order].cpu(),
        "te_boxes": te["pred_boxes"][b, order].float().cpu(),
        "te_query_index": order.cpu(),
        "te_image_size": te["image_sizes"][b].to(torch.int64).cpu(),
        "lcte": te["pred_lcte"][0][b][lane_order][:, order].float().sigmoid().cpu(),
    }


class TopoMaskModule(pl.LightningModule):
    """Trainable TopoMaskV3.

    Args:
        bev_encoder: images (+ LiDAR) -> BEV pyramid; called as ``bev_encoder(images, intrinsics, cam_to_ego, lidar,
            rigs=..., tables=...)`` and returning the scales 1, 1/2, 1/4.
        decoder: the lane decoder (:class:`TopoMaskV3`).
        criterion: the set criterion.
        optim: optimiser settings.
        predict_top_k: queries kept per frame in raw outputs (``None`` = all).
        val_scorer: called on the merged raw validation outputs ``{frame_key: outputs}`` at the end of a
            validation epoch; returns ``{name: float}`` metrics that are logged under ``val/``.
        te: the traffic-element branch (``te.enabled``), or ``None``: then the module is the lane-only one, with
            exactly its parameters, outputs and losses. With it, batches carry ``te_images``, ``te_sizes`` and
            ``te_targets`` (:class:`topomask.lit.datamodule.OpenLaneV2Dataset` with ``traffic_elements=True``),
            the outputs ``te`` and the losses the TE terms (``L_total = L_l + L_t + L_ll + L_lt``).
        te_top_k: TE queries kept per frame in raw outputs (``None`` = all).
    """

    def __init__(self, bev_encoder: nn.Module, decoder: TopoMaskV3, criterion: SetCriterion,
                 optim: OptimSettings | None = None, predict_top_k: int | None = None,
                 val_scorer: Callable[[dict], dict[str, float]] | None = None, te: TeBranch | None = None,
                 te_top_k: int | None = None) -> None:
        super().__init__()
        self.bev_encoder = bev_encoder
        self.decoder = decoder
        self.criterion = criterion
        self.optim = optim or OptimSettings()
        self.predict_top_k = predict_top_k
        self.val_scorer = val_scorer
        self._val_raw: dict[Hashable, dict[str, Tensor]] = {}
        if te is not None:
            self.te = te
        self.te_top_k = te_top_k

    @property
    def te_branch(self) -> TeBranch | None:
        """The traffic-element branch, ``None`` for a lane-only module (which has no ``te`` submodule at all)."""
        return self._modules.get("te")  # type: ignore[return-value]

    def forward(self, batch: Mapping[str, Any]) -> dict:
        """Network outputs (:meth:`TopoMaskV3.forward`) for a collated batch, with ``te`` (the TE branch's
        outputs, :meth:`TeBranch.forward`, plus ``image_sizes``) when the branch is on."""
        bev = self.bev_encoder(batch["images"], batch["intrinsics"], batch["cam_to_ego"], batch.get("lidar"),
                               rigs=batch.get("rigs"), tables=batch.get("pooling_tables"))
        outputs = self.decoder(list(bev))
        if self.te_branch is not None:
            if "te_images" not in batch:
                raise KeyError("te.enabled: the batch has no 'te_images'; build the data module with "
                               "traffic_elements=True")
            lane_queries = [outputs["lane_queries"]] + [aux["lane_queries"] for aux in outputs["aux_outputs"]]
            outputs["te"] = self.te_branch(batch["te_images"], lane_queries, batch.get("te_targets"))
            outputs["te"]["image_sizes"] = batch["te_sizes"]
        return outputs

    def compute_losses(self, batch: Mapping[str, Any]) -> tuple[dict, dict[str, Tensor]]:
        """Network outputs and weighted loss terms (``"loss"`` = their sum) of a collated batch."""
        outputs = self(batch)
        if self.te_branch is None:
            return outputs, self.criterion(outputs, batch["targets"])
        losses, matchings = self.criterion.losses_and_indices(outputs, batch["targets"])
        te_losses = self.te_branch.criterion(outputs["te"], batch["te_targets"], matchings)
        total = losses.pop("loss") + torch.stack(list(te_losses.values())).sum()
        return outputs, {**losses, **te_losses, "loss": total}

    def training_step(self, batch: Mapping[str, Any], batch_idx: int) -> Tensor:
        _, losses = self.compute_losses(batch)
        size = len(batch["targets"])
        self.log("train/loss", losses["loss"], prog_bar=True, batch_size=size)
        final_terms = {k: v for k, v in losses.items() if k != "loss" and not k[-1].isdigit()}
        self.log_dict({f"train/{k}": v for k, v in final_terms.items()}, batch_size=size)
        return losses["loss"]

    def validation_step(self, batch: Mapping[str, Any], batch_idx: int) -> None:
        outputs, losses = self.compute_losses(batch)
        self.log("val/loss", losses["loss"], batch_size=len(batch["targets"]), sync_dist=True)
        if self.val_scorer is not None:
            self._val_raw.update(raw_frame_outputs(outputs, list(batch["keys"]), self.predict_top_k,
                                                    te_top_k=self.te_top_k))

    def on_validation_epoch_end(self) -> None:
        if self.val_scorer is None or not self._val_raw:
            return
        metrics = self.val_scorer(self._val_raw)
        self._val_raw = {}
        self.log_dict({f"val/{k}": float(v) for k, v in metrics.items()}, sync_dist=True)

    def predict_step(self, batch: Mapping[str, Any], batch_idx: int, dataloader_idx: int = 0) -> dict:
        """Raw outputs ``{frame_key: {name: tensor}}`` of the frames of ``batch`` (:func:`raw_frame_outputs`)."""
        return raw_frame_outputs(self(batch), list(batch["keys"]), self.predict_top_k, te_top_k=self.te_top_k)

    def _fp16_scaled(self) -> bool:
        return self._trainer is not None and str(self.trainer.precision).startswith("16")

    def configure_gradient_clipping(self, optimizer: torch.optim.Optimizer, gradient_clip_val: float | None = None,
                                    gradient_clip_algorithm: str | None = None) -> None:
        """Clip as Lightning does (``trainer.gradient_clip_val``, norm or value), but directly on the gradients:
        Lightning's mixed-precision plugin refuses to clip for a fused optimizer even under bf16, where there
        is no gradient scaler and nothing to unscale. fp16 (scaled, non-fused optimizer) keeps Lightning's path."""
        if self._fp16_scaled() or not gradient_clip_val:
            super().configure_gradient_clipping(optimizer, gradient_clip_val, gradient_clip_algorithm)
        elif gradient_clip_algorithm == "value":
            torch.nn.utils.clip_grad_value_(self.parameters(), gradient_clip_val)
        else:
            torch.nn.utils.clip_grad_norm_(self.parameters(), gradient_clip_val)

    def configure_optimizers(self) -> dict:
        te = self.te_branch
        optimizer = build_optimizer(self.bev_encoder, nn.ModuleList([self.decoder, self.criterion]), self.optim,
                                    fused=not self._fp16_scaled(),
                                    extra_groups=None if te is None else te_parameter_groups(te, self.optim.lr))
        total = self.trainer.estimated_stepping_batches if self._trainer is not None else 1
        scheduler = build_scheduler(optimizer, int(total), self.optim)
        return {"optimizer": optimizer, "lr_scheduler": {"scheduler": scheduler, "interval": "step"}}
