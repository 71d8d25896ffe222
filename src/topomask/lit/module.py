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

from topomask.lit.optim import OptimSettings, build_optimizer, build_scheduler
from topomask.model.criterion import SetCriterion
from topomask.model.heads import NUM_DIRECTIONS
from topomask.model.topomaskv3 import TopoMaskV3

RAW_FIELDS = ("scores", "labels", "class_probs", "masks", "offsets", "heights", "beziers", "topology", "query_index")


@torch.no_grad()
def raw_frame_outputs(outputs: Mapping[str, Any], keys: list[Hashable], top_k: int | None = None,
                      dense_dtype: torch.dtype = torch.float16) -> dict[Hashable, dict[str, Tensor]]:
    """Per-frame raw network outputs of the final decoder layer, for decoding and caching.

    Queries are ranked by confidence (max quad-direction probability, no-object excluded) and the
    best ``top_k`` are kept (all when ``None``), in rank order. Per frame, ``K`` queries:

    * ``scores (K,)`` float32 confidence; ``labels (K,)`` int64 quad direction 0..3;
      ``class_probs (K, 5)`` float32 softmax including no-object; ``query_index (K,)`` int64;
    * ``masks (K, H, W)`` mask **probabilities** (sigmoid), ``dense_dtype``;
    * ``offsets (K, 2, H, W)`` pixels ``(dr, dc)`` and ``heights (K, H, W)`` normalised height, when
      those heads are on, ``dense_dtype``;
    * ``beziers (K, 4, 3)`` float32 normalised control points, when the Bezier head is on;
    * ``topology (K, K)`` float32 successor probabilities (sigmoid), row = predecessor.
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
        frames[key] = frame
    return frames


class TopoMaskModule(pl.LightningModule):
    """Trainable TopoMaskV3.

    Args:
        bev_encoder: images (+ LiDAR) -> BEV pyramid; called as
            ``bev_encoder(images, intrinsics, cam_to_ego, lidar)`` and returning the scales 1, 1/2, 1/4.
        decoder: the lane decoder (:class:`TopoMaskV3`).
        criterion: the set criterion.
        optim: optimiser settings.
        predict_top_k: queries kept per frame in raw outputs (``None`` = all).
        val_scorer: called on the merged raw validation outputs ``{frame_key: outputs}`` at the end of a
            validation epoch; returns ``{name: float}`` metrics that are logged under ``val/``.
    """

    def __init__(self, bev_encoder: nn.Module, decoder: TopoMaskV3, criterion: SetCriterion,
                 optim: OptimSettings | None = None, predict_top_k: int | None = None,
                 val_scorer: Callable[[dict], dict[str, float]] | None = None) -> None:
        super().__init__()
        self.bev_encoder = bev_encoder
        self.decoder = decoder
        self.criterion = criterion
        self.optim = optim or OptimSettings()
        self.predict_top_k = predict_top_k
        self.val_scorer = val_scorer
        self._val_raw: dict[Hashable, dict[str, Tensor]] = {}

    def forward(self, batch: Mapping[str, Any]) -> dict:
        """Network outputs (:meth:`TopoMaskV3.forward`) for a collated batch."""
        bev = self.bev_encoder(batch["images"], batch["intrinsics"], batch["cam_to_ego"], batch.get("lidar"))
        return self.decoder(list(bev))

    def compute_losses(self, batch: Mapping[str, Any]) -> tuple[dict, dict[str, Tensor]]:
        """Network outputs and weighted loss terms (``"loss"`` = their sum) of a collated batch."""
        outputs = self(batch)
        return outputs, self.criterion(outputs, batch["targets"])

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
            self._val_raw.update(raw_frame_outputs(outputs, list(batch["keys"]), self.predict_top_k))

    def on_validation_epoch_end(self) -> None:
        if self.val_scorer is None or not self._val_raw:
            return
        metrics = self.val_scorer(self._val_raw)
        self._val_raw = {}
        self.log_dict({f"val/{k}": float(v) for k, v in metrics.items()}, sync_dist=True)

    def predict_step(self, batch: Mapping[str, Any], batch_idx: int, dataloader_idx: int = 0) -> dict:
        """Raw outputs ``{frame_key: {name: tensor}}`` of the frames of ``batch`` (:func:`raw_frame_outputs`)."""
        return raw_frame_outputs(self(batch), list(batch["keys"]), self.predict_top_k)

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
        optimizer = build_optimizer(self.bev_encoder, nn.ModuleList([self.decoder, self.criterion]), self.optim,
                                    fused=not self._fp16_scaled())
        total = self.trainer.estimated_stepping_batches if self._trainer is not None else 1
        scheduler = build_scheduler(optimizer, int(total), self.optim)
        return {"optimizer": optimizer, "lr_scheduler": {"scheduler": scheduler, "interval": "step"}}
