"""TopoMaskV3 lane decoder: BEV pyramid -> per-query class, mask, offset, height, Bezier and topology.

This module starts at the BEV feature maps (the output of ``topomask.model.bev``); the image
backbone and the BEV encoder are composed around it in ``topomask.lit``.
"""

from __future__ import annotations

from torch import Tensor, nn

from topomask.model.decoder import AttentionKind, TransformerDecoder, stack_predictions
from topomask.model.heads import PredictionHeads
from topomask.model.pixel_decoder import PixelDecoder
from topomask.model.topology import LaneTopologyHead


def resolve_bezier_head(attention: AttentionKind, bezier_head: bool | None) -> bool:
    """The Bezier head switch: ``None`` means "on exactly when BDA needs it"; BDA with ``False`` is an error."""
    if attention == "bda":
        if bezier_head is False:
            raise ValueError("attention='bda' needs the Bezier head (it samples around predicted control points); "
                             "set heads.bezier_head=true or leave it unset")
        return True
    return bool(bezier_head)


class TopoMaskV3(nn.Module):
    """Pixel decoder + transformer decoder + heads + lane-lane topology head.

    Args:
        in_channels: channels of each BEV level (scales 1, 1/2, 1/4; finest first).
        hidden_dim: transformer width (paper: 256).
        mask_dim: per-pixel feature channels (256).
        num_queries: lane queries (200).
        encoder_layers: pixel-decoder layers (6).
        decoder_layers: transformer-decoder layers (10).
        attention: ``"ma"`` (masked attention) or ``"bda"`` (Bezier deformable attention).
        offset_head, height_head: dense offset / height heads.
        bezier_head: Bezier head; ``None`` = on for BDA, off for MA.
        num_control_points: Bezier control points (4).
        n_heads, encoder_points, encoder_ffn_dim, decoder_ffn_dim, bda_points, topology_dim: widths
            (Mask2Former: 8 heads, 4 points, 1024 / 2048 FFN; TopoNet: 128 topology projection). ``n_heads``
            sets the pixel decoder, self-attention and MA; BDA has one head per control point (TopoBDA).
    """

    def __init__(self, in_channels: list[int], hidden_dim: int = 256, mask_dim: int = 256, num_queries: int = 200,
                 encoder_layers: int = 6, decoder_layers: int = 10, attention: AttentionKind = "ma",
                 offset_head: bool = True, height_head: bool = True, bezier_head: bool | None = None,
                 num_control_points: int = 4, n_heads: int = 8, encoder_points: int = 4, encoder_ffn_dim: int = 1024,
                 decoder_ffn_dim: int = 2048, bda_points: int = 4, topology_dim: int = 128) -> None:
        super().__init__()
        if attention not in ("ma", "bda"):
            raise ValueError(f"attention must be 'ma' or 'bda', got {attention!r}")
        self.attention = attention
        self.bezier_head = resolve_bezier_head(attention, bezier_head)
        self.offset_head, self.height_head = offset_head, height_head
        self.pixel_decoder = PixelDecoder(list(in_channels), hidden_dim, mask_dim, encoder_layers, n_heads,
                                          encoder_points, encoder_ffn_dim)
        heads = PredictionHeads(hidden_dim, mask_dim, offset_head, height_head, self.bezier_head, num_control_points)
        self.decoder = TransformerDecoder(heads, hidden_dim, num_queries, decoder_layers, len(in_channels), attention,
                                          n_heads, decoder_ffn_dim, bda_points)
        self.topology = LaneTopologyHead(hidden_dim, topology_dim)

    def forward(self, bev_features: list[Tensor]) -> dict:
        """Args:
            bev_features: BEV maps ``[(B, C, H, W), (B, C, H/2, W/2), (B, C, H/4, W/4)]``.

        Returns:
            ``pred_logits (B, Q, 5)``, ``pred_masks (B, Q, H, W)`` (logits), ``pred_offsets (B, Q, 2, H, W)``
            (pixels), ``pred_heights (B, Q, H, W)`` (normalised), ``pred_beziers (B, Q, 4, 3)``
            (normalised) for the heads switched on, ``pred_topology (B, Q, Q)`` (logits) and
            ``aux_outputs``: the earlier layers' prediction dicts, each with its own ``pred_topology``; every
            prediction also carries ``lane_queries (B, Q, C)``, the normalised queries it was predicted from (input
            of the lane-TE topology head of ``topomask.model.te``; no parameters, no computation added).

        The one topology head scores every prediction's queries, as TopoNet scores every decoder layer's
        (there with one cloned head per layer; here shared, as Mask2Former shares the other heads).
        """
        mask_features, levels = self.pixel_decoder(bev_features)
        predictions, queries = self.decoder(mask_features, levels)
        for prediction, layer_queries in zip(predictions, queries):
            prediction["pred_topology"] = self.topology(layer_queries)
            prediction["lane_queries"] = layer_queries
        return stack_predictions(predictions)
