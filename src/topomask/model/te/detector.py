"""DAB-DETR traffic-element detector on the front camera, with optional DN-DETR denoising queries.

backbone (:class:`TeBackbone`) -> 1x1 input projection -> DETR encoder with 2D sine positions -> DAB-DETR decoder
(:class:`DabDecoder`) on ``num_queries`` learnt anchors (DAB-DETR ``refpoint_embed``, stored before the sigmoid)
with the "no label" content query of DN-DETR -> shared heads: ``class_embed`` (linear, 13 attribute logits for
the sigmoid focal loss, bias initialised to the prior 0.01 as DAB-DETR) and ``box_head`` (MLP, last layer zero
initialised as DAB-DETR). Training with DN on prepends the DN queries (:mod:`topomask.model.te.dn`); their
predictions go to ``outputs["dn"]`` only, so they never reach the matching queries' outputs or the predictions.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor, nn

from topomask.model.heads import MLP
from topomask.model.pixel_decoder import sine_position_encoding
from topomask.model.te.backbone import TeBackbone
from topomask.model.te.boxes import inverse_sigmoid
from topomask.model.te.dn import DnSettings, make_dn_queries
from topomask.model.te.targets import NUM_ATTRIBUTES, TeTargets
from topomask.model.te.transformer import DabDecoder, EncoderLayer


class TeDetector(nn.Module):
    """Front image ``(B, 3, H, W)`` -> TE queries, attribute logits and boxes.

    Args:
        backbone: the TE branch's own backbone.
        hidden_dim, num_queries, encoder_layers, decoder_layers, n_heads, ffn_dim: sizes (DAB-DETR: 256, 300, 6,
            6, 8, 2048; the paper preset keeps TopoNet's 100 TE queries).
        dn: denoising-query settings (used in training only).
        num_classes: attribute classes (OpenLane-V2: 13).
    """

    def __init__(self, backbone: TeBackbone, hidden_dim: int = 256, num_queries: int = 100, encoder_layers: int = 6,
                 decoder_layers: int = 6, n_heads: int = 8, ffn_dim: int = 2048, dn: DnSettings | None = None,
                 num_classes: int = NUM_ATTRIBUTES) -> None:
        super().__init__()
        self.backbone = backbone
        self.hidden_dim, self.num_queries, self.num_classes = hidden_dim, num_queries, num_classes
        self.dn = dn or DnSettings(enabled=False)
        self.input_proj = nn.Conv2d(backbone.out_channels, hidden_dim, 1)
        self.encoder = nn.ModuleList(EncoderLayer(hidden_dim, n_heads, ffn_dim) for _ in range(encoder_layers))
        self.box_head = MLP(hidden_dim, hidden_dim, 4, 3)
        nn.init.zeros_(self.box_head.layers[-1].weight)
        nn.init.zeros_(self.box_head.layers[-1].bias)
        self.decoder = DabDecoder(hidden_dim, n_heads, ffn_dim, decoder_layers, self.box_head)
        self.class_embed = nn.Linear(hidden_dim, num_classes)
        nn.init.constant_(self.class_embed.bias, -math.log((1 - 0.01) / 0.01))
        self.refpoint_embed = nn.Embedding(num_queries, 4)
        self.label_embed = nn.Embedding(num_classes + 1, hidden_dim - 1)

    def _content(self, labels: Tensor, indicator: float) -> Tensor:
        flag = torch.full((*labels.shape, 1), indicator, device=labels.device)
        return torch.cat([self.label_embed(labels), flag.to(self.label_embed.weight.dtype)], dim=-1)

    def forward(self, images: Tensor, targets: list[TeTargets] | None = None) -> dict:
        """Args:
            images: ``(B, 3, H, W)`` TE input (:class:`topomask.model.te.image.TeImageTransform`).
            targets: per image, for the DN queries (used when training with DN on).

        Returns:
            ``pred_logits (B, Q, 13)``, ``pred_boxes (B, Q, 4)`` (normalised cxcywh), ``queries (B, Q, C)`` (final
            normalised decoder queries), ``aux_outputs`` (earlier layers' ``pred_logits`` / ``pred_boxes``) and,
            with DN queries, ``dn``: their per-layer predictions and targets.
        """
        feats = self.input_proj(self.backbone(images))
        batch, channels, h, w = feats.shape
        pos = sine_position_encoding(h, w, channels, feats.device, feats.dtype).flatten(1).T[None].expand(batch, -1, -1)
        memory = feats.flatten(2).transpose(1, 2)
        for layer in self.encoder:
            memory = layer(memory, pos)
        no_label = torch.full((batch, self.num_queries), self.num_classes, dtype=torch.int64, device=feats.device)
        tgt = self._content(no_label, 0.0)
        anchors = self.refpoint_embed.weight.sigmoid()[None].expand(batch, -1, -1)
        dn = None
        if self.training and self.dn.enabled and targets is not None:
            dn = make_dn_queries([t.labels for t in targets], [t.boxes for t in targets], self.num_queries,
                                 self.num_classes, self.dn)
        blocked, n_dn = None, 0
        if dn is not None:
            n_dn = dn.labels.shape[1]
            tgt = torch.cat([self._content(dn.labels, 1.0), tgt], dim=1)
            anchors = torch.cat([inverse_sigmoid(dn.boxes).sigmoid(), anchors], dim=1)
            blocked = dn.blocked
        hidden, boxes = self.decoder(tgt, anchors, memory, pos, blocked)
        logits = [self.class_embed(x) for x in hidden]
        layers = [{"pred_logits": c[:, n_dn:], "pred_boxes": b[:, n_dn:]} for c, b in zip(logits, boxes)]
        out: dict = {**layers[-1], "queries": hidden[-1][:, n_dn:], "aux_outputs": layers[:-1]}
        if dn is not None:
            dn_layers = [{"pred_logits": c[:, :n_dn], "pred_boxes": b[:, :n_dn]} for c, b in zip(logits, boxes)]
            out["dn"] = {**dn_layers[-1], "aux_outputs": dn_layers[:-1], "target_labels": dn.target_labels,
                         "target_boxes": dn.target_boxes, "valid": dn.valid}
        return out
