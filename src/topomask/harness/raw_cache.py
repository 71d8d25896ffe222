"""Cache of a trained run's raw per-query network outputs on an evaluation set, streamed to disk frame by frame.

The eval task re-decodes these under other decoding settings (τ, post-processing, proposals) and
re-scores them under other topology modes, so threshold / post-processing / proposal / remapping
tables never re-run the network. The cache lives in the training run's folder, keyed by the
evaluation data (``jobs.data_key``), and is written atomically: a half-written cache is never read.

Raw outputs are ``{frame_key: {name: np.ndarray}}`` as the LightningModule's ``predict_step``
returns them (tensors are moved to CPU numpy here). At the paper preset one frame's dense fields (100 queries'
masks, offsets and heights on the 200 x 104 grid, float16) are 16.6 MB, so Subset A's ~4,800 val frames would be
80 GB of RAM if held together. Instead:

* :class:`FrameWriter` appends each frame as soon as ``predict_step`` returns it (through
  :class:`CacheWriterCallback`, a Lightning ``BasePredictionWriter``), so prediction holds one batch;
* the dense fields are stored **sparsely**: only the pixels whose mask probability is at least ``min_prob`` (the
  lowest τ any table decodes at, 0.01 by default: ``raw_cache.min_prob``) keep their mask, offset and height values,
  with the pixel set as a zlib-compressed bit mask; offsets and heights are kept as well at the cells where the
  single-proposal decoder reads them (:func:`single_proposal_cells`). The decoder
  (:mod:`topomask.raster.decode_numpy`) reads nothing else, so for every τ >= ``min_prob`` a frame decodes
  exactly as its dense outputs do (on the CPU recipe's 224 val frames: identical points and topology for τ 0.01 to
  0.95, all proposal kinds, mask and fusion outputs; 0.09 MB a frame against 1.67 MB dense);
* :class:`RawCache` is a read-only mapping over the file that loads one frame per access, so decoding iterates
  the frames with one of them in memory.

File layout (``raw_outputs/<data key>.frames``): :data:`MAGIC`, then one pickle ``(key, packed frame)`` per
frame, then a pickled footer ``{"keys", "offsets", "min_prob", "batches"}``, its byte offset (8 bytes, little
endian) and :data:`MAGIC` again. A file without both magics or with a footer that does not unpickle is corrupt.
"""

from __future__ import annotations

import pickle
import zlib
from collections.abc import Callable, Hashable, Iterator, Mapping
from pathlib import Path
from typing import Any, BinaryIO

import numba
import numpy as np
from lightning.pytorch.callbacks import BasePredictionWriter

from topomask.io import write_atomic

RawOutputs = Mapping[Hashable, Mapping[str, Any]]
RAW_DIR = "raw_outputs"
SUFFIX = ".frames"
MAGIC = b"TOPOMASK-RAW-v1\n"
#: the dense per-query fields stored only at the pixels of probability >= ``min_prob``
SPARSE_FIELDS = ("masks", "offsets", "heights")
#: default lowest mask probability kept (the supplementary's threshold table goes down to τ = 0.01)
DEFAULT_MIN_PROB = 0.01
_OFFSET_BYTES = 8


class RawCacheError(ValueError):
    """A raw-output cache file that cannot be read (truncated, not a cache, corrupt)."""


def cache_path(trained_dir: Path, key: str) -> Path:
    return trained_dir / RAW_DIR / f"{key}{SUFFIX}"


def to_numpy(value: Any) -> Any:
    """Tensors (any device) -> numpy; containers recursively; everything else unchanged."""
    if hasattr(value, "detach") and hasattr(value, "cpu"):
        return value.detach().cpu().numpy()
    if isinstance(value, Mapping):
        return {k: to_numpy(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return type(value)(to_numpy(v) for v in value)
    return value


def pack_frame(frame: Mapping[str, Any], min_prob: float, key: Hashable = None) -> dict[str, Any]:
    """The stored form of one frame's raw outputs: every field as given, except ``masks (K, H, W)``,
    ``offsets (K, 2, H, W)`` and ``heights (K, H, W)``, kept only at the pixels with ``masks >= min_prob``
    (compared in float64, as the decoder compares a probability with τ) and, for the two fields, at the
    :func:`single_proposal_cells` of the query's ``labels``.

    Raises:
        ValueError: ``offsets`` / ``heights`` whose shape does not match ``masks`` (names ``key`` and the field).
    """
    fields = {name: value for name, value in frame.items() if name not in SPARSE_FIELDS}
    if "masks" not in frame:
        return {"fields": fields, "sparse": None}
    masks = np.asarray(frame["masks"])
    if masks.ndim != 3:
        raise ValueError(f"raw outputs: frame {key!r} field 'masks' must be (K, H, W), got shape {masks.shape}")
    n_q, height, width = masks.shape
    expected = {"offsets": (n_q, 2, height, width), "heights": (n_q, height, width)}
    for name, shape in expected.items():
        if name in frame and np.shape(frame[name]) != shape:
            raise ValueError(f"raw outputs: frame {key!r} field {name!r} must have shape {shape} (as 'masks' "
                             f"{masks.shape}), got {np.shape(frame[name])}")
    prob = np.asarray(masks, dtype=np.float64)
    keep = prob >= min_prob
    sparse: dict[str, Any] = {"shape": masks.shape, "pixels": _pack_bits(keep), "masks": masks[keep]}
    if "offsets" in frame or "heights" in frame:
        # offsets and heights also where the single-proposal path reads them (see single_proposal_cells)
        extra = single_proposal_cells(prob, keep, frame.get("labels")) & ~keep
        fields_at = keep | extra
        sparse["field_pixels"] = _pack_bits(extra)
        if "offsets" in frame:
            sparse["offsets"] = np.moveaxis(np.asarray(frame["offsets"]), 1, -1)[fields_at]  # (n, 2) (dr, dc)
        if "heights" in frame:
            sparse["heights"] = np.asarray(frame["heights"])[fields_at]
    return {"fields": fields, "sparse": sparse}


def single_proposal_cells(prob: np.ndarray, keep: np.ndarray, labels: np.ndarray | None) -> np.ndarray:
    """``(K, H, W)`` bool: every cell at which the single-proposal decoder could read an offset and a height, at
    any τ whose pixels are among ``keep``.

    That decoder (:mod:`topomask.raster.decode_numpy`) takes, for each grid row of a query labelled up / down
    (each column for left / right), the mean column (row) of the row's pixels with probability >= τ, and reads the
    fields at the cell ``floor(mean + 0.5)``, which need not be a mask pixel (a row with two blobs). Raising τ drops
    the row's pixels in increasing order of probability, so the means it can see are the running means of the
    row's kept pixels taken in decreasing order of probability: at most one cell per kept pixel. Without
    ``labels`` both axes are covered.
    """
    rows = np.ones(prob.shape[0], dtype=np.bool_)
    if labels is None:
        return _running_mean_cells(prob, keep, rows) | _running_mean_cells(prob, keep, ~rows)
    # quad directions 0, 1 (up / down) run along x: their lines are grid rows (topomask.raster.direction)
    return _running_mean_cells(prob, keep, np.asarray(labels) <= 1)


@numba.njit(cache=True)
def _running_mean_cells(prob: np.ndarray, keep: np.ndarray, along_x: np.ndarray) -> np.ndarray:
    n_q, height, width = prob.shape
    out = np.zeros(prob.shape, dtype=np.bool_)
    for q in range(n_q):
        n_lines, n_pos = (height, width) if along_x[q] else (width, height)
        position = np.empty(n_pos, dtype=np.int64)
        value = np.empty(n_pos)
        for line in range(n_lines):
            n = 0
            for pos in range(n_pos):
                i, j = (line, pos) if along_x[q] else (pos, line)
                if keep[q, i, j]:
                    position[n] = pos
                    value[n] = -prob[q, i, j]
                    n += 1
            order = np.argsort(value[:n], kind="mergesort")
            total = 0.0
            for k in range(n):
                total += position[order[k]]
                cell = int(np.floor(total / (k + 1) + 0.5))
                if along_x[q]:
                    out[q, line, cell] = True
                else:
                    out[q, cell, line] = True
    return out


def _pack_bits(mask: np.ndarray) -> bytes:
    return zlib.compress(np.packbits(mask, axis=None).tobytes(), 1)


def _unpack_bits(data: bytes, shape: tuple[int, ...]) -> np.ndarray:
    bits = np.frombuffer(zlib.decompress(data), dtype=np.uint8)
    return np.unpackbits(bits, count=int(np.prod(shape))).reshape(shape).astype(bool)


def unpack_frame(packed: Mapping[str, Any]) -> dict[str, Any]:
    """The frame :func:`pack_frame` stored, with the dense fields rebuilt (0 at every pixel not kept)."""
    frame = dict(packed["fields"])
    sparse = packed["sparse"]
    if sparse is None:
        return frame
    shape = tuple(sparse["shape"])
    keep = _unpack_bits(sparse["pixels"], shape)
    masks = np.zeros(shape, dtype=sparse["masks"].dtype)
    masks[keep] = sparse["masks"]
    frame["masks"] = masks
    if "field_pixels" in sparse:
        fields_at = keep | _unpack_bits(sparse["field_pixels"], shape)
        if "offsets" in sparse:
            offsets = np.zeros((*shape, 2), dtype=sparse["offsets"].dtype)
            offsets[fields_at] = sparse["offsets"]
            frame["offsets"] = np.ascontiguousarray(np.moveaxis(offsets, -1, 1))
        if "heights" in sparse:
            heights = np.zeros(shape, dtype=sparse["heights"].dtype)
            heights[fields_at] = sparse["heights"]
            frame["heights"] = heights
    return frame


def _check_finite(key: Hashable, frame: Mapping[str, Any]) -> None:
    for name, value in frame.items():
        if isinstance(value, np.ndarray) and value.dtype.kind == "f" and np.isnan(value).any():
            raise ValueError(f"raw outputs: frame {key!r} field {name!r} contains NaN")


class FrameWriter:
    """Appends frames to an open cache file (see the module docstring for the layout); :meth:`finish` writes the
    footer. Use through :func:`load_or_compute`, which makes the file atomic."""

    def __init__(self, fh: BinaryIO, min_prob: float) -> None:
        self._fh, self.min_prob = fh, float(min_prob)
        self._offsets: dict[Hashable, int] = {}
        self.batches = 0
        fh.write(MAGIC)

    def add(self, key: Hashable, outputs: Mapping[str, Any]) -> None:
        """Store one frame (tensors moved to numpy); a frame key seen twice or a NaN is an error."""
        if key in self._offsets:
            raise ValueError(f"raw outputs: frame {key!r} returned twice by predict_step")
        frame = to_numpy(dict(outputs))
        _check_finite(key, frame)
        self._offsets[key] = self._fh.tell()
        pickle.dump((key, pack_frame(frame, self.min_prob, key)), self._fh, protocol=pickle.HIGHEST_PROTOCOL)

    def add_batch(self, batch: Any) -> None:
        """Store every frame of one ``predict_step`` result ``{frame_key: {name: array}}``."""
        if not isinstance(batch, Mapping):
            raise TypeError(
                f"predict_step must return {{frame_key: {{name: array}}}} per batch, got {type(batch).__name__}"
            )
        for key, outputs in batch.items():
            self.add(key, outputs)
        self.batches += 1

    def finish(self) -> None:
        start = self._fh.tell()
        footer = {"keys": list(self._offsets), "offsets": list(self._offsets.values()), "min_prob": self.min_prob,
                  "batches": self.batches}
        pickle.dump(footer, self._fh, protocol=pickle.HIGHEST_PROTOCOL)
        self._fh.write(start.to_bytes(_OFFSET_BYTES, "little") + MAGIC)


class CacheWriterCallback(BasePredictionWriter):
    """Lightning callback that hands each predicted batch to a :class:`FrameWriter` (``trainer.predict(...,
    return_predictions=False)`` then keeps nothing in memory)."""

    def __init__(self, writer: FrameWriter) -> None:
        super().__init__(write_interval="batch")
        self.writer = writer

    def write_on_batch_end(self, trainer: Any, pl_module: Any, prediction: Any, batch_indices: Any, batch: Any,
                           batch_idx: int, dataloader_idx: int = 0) -> None:
        self.writer.add_batch(prediction)


class RawCache(Mapping):
    """Read-only ``{frame_key: {name: np.ndarray}}`` over a cache file: each access reads and unpacks one frame.

    Attributes:
        path: the file; ``min_prob``: the lowest mask probability it kept; ``batches``: network batches that
        wrote it.

    Raises:
        RawCacheError: the file is truncated, not a cache or corrupt (the message names it).
    """

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        tail = len(MAGIC) + _OFFSET_BYTES
        try:
            with self.path.open("rb") as fh:
                head = fh.read(len(MAGIC))
                size = fh.seek(0, 2)
                if head != MAGIC or size < len(MAGIC) + tail:
                    raise RawCacheError(f"{self.path}: not a raw-output cache (no {MAGIC!r} header)")
                fh.seek(size - tail)
                end = fh.read(tail)
                if end[_OFFSET_BYTES:] != MAGIC:
                    raise RawCacheError(f"{self.path}: truncated raw-output cache (no end marker); delete it to "
                                        "recompute it")
                fh.seek(int.from_bytes(end[:_OFFSET_BYTES], "little"))
                footer = pickle.load(fh)
        except RawCacheError:
            raise
        except (pickle.UnpicklingError, EOFError, ValueError, TypeError) as err:
            raise RawCacheError(f"{self.path}: corrupt raw-output cache footer ({err}); delete it to recompute "
                                "it") from err
        self._offsets: dict[Hashable, int] = dict(zip(footer["keys"], footer["offsets"], strict=True))
        self.min_prob = float(footer["min_prob"])
        self.batches = int(footer["batches"])

    def __getitem__(self, key: Hashable) -> dict[str, Any]:
        offset = self._offsets[key]
        with self.path.open("rb") as fh:
            fh.seek(offset)
            try:
                stored_key, packed = pickle.load(fh)
            except (pickle.UnpicklingError, EOFError) as err:
                raise RawCacheError(f"{self.path}: frame {key!r} at byte {offset} is corrupt ({err})") from err
        if stored_key != key:
            raise RawCacheError(f"{self.path}: byte {offset} holds frame {stored_key!r}, the index says {key!r}")
        return unpack_frame(packed)

    def __iter__(self) -> Iterator[Hashable]:
        return iter(self._offsets)

    def __len__(self) -> int:
        return len(self._offsets)


def write_cache(path: Path, fill: Callable[[FrameWriter], None], min_prob: float = DEFAULT_MIN_PROB) -> RawCache:
    """Write a cache at ``path`` atomically: ``fill(writer)`` adds the frames (temp file + rename)."""

    def write(fh: BinaryIO) -> None:
        writer = FrameWriter(fh, min_prob)
        fill(writer)
        writer.finish()

    write_atomic(path, write)
    return RawCache(path)


def write_frames(path: Path, raw: RawOutputs, min_prob: float = DEFAULT_MIN_PROB) -> RawCache:
    """Write the in-memory raw outputs ``raw`` as a cache at ``path`` (one batch)."""
    return write_cache(path, lambda writer: writer.add_batch(raw), min_prob)


def load_or_compute(path: Path, compute: Callable[[FrameWriter], None],
                    min_prob: float = DEFAULT_MIN_PROB) -> tuple[RawCache, int]:
    """The cached raw outputs at ``path``, or ``compute(writer)`` (which pushes the frames into ``writer``) written
    there; a cache that kept only probabilities above ``min_prob`` cannot serve it and is computed again.

    Returns (raw outputs, network batches run now: 0 on a cache hit).
    """
    if path.is_file():
        cached = RawCache(path)
        if cached.min_prob <= min_prob:
            return cached, 0
        print(f"[topomask] {path} kept mask probabilities >= {cached.min_prob:g}, this evaluation needs >= "
              f"{min_prob:g}: computing it again")
    raw = write_cache(path, compute, min_prob)
    return raw, raw.batches
