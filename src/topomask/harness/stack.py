"""topomask's own stack behind the harness's pipeline interface (``topomask.harness.pipeline``).

* prepare / ground truth: the synthetic world (``topomask.synth``, cached by its config hash) or a
  folder of AV2 logs, turned into OpenLane-V2 collections for ``range`` and ``split`` by
  ``topomask.gt.build_dataset`` (resumable, cached under ``<cache>/gt/<source key>/<range>``), or
  an OpenLane-V2 release's collected pickles (``data=openlane_v2``).
* datamodule / module: ``topomask.lit`` (OpenLaneV2DataModule, ``factory.module_from_config``) with
  the BEV encoder instantiated from ``cfg.bev`` (its ``_target_`` form).
* decode: per frame, the mask path of ``topomask.raster.decode_with_options`` (τ, proposals,
  post-processing, offsets / heights on or off), the Bezier path (denormalised control points
  sampled at N points) or their fusion (``topomask.raster.fuse``), as an OpenLane-V2 submission.
* evaluate: ``topomask.metrics.evaluate``.
* baselines: the empty / constant / retrieval reference predictions of :mod:`topomask.baselines` on the
  same val frames (the constant lane set searched once per dataset and cached beside the GT).
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from functools import cache, lru_cache
from pathlib import Path
from typing import Any

import numpy as np
from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf

from topomask.harness.hashing import digest
from topomask.harness.tasks import global_rank

# ------------------------------------------------------------------ data


@cache
def _dataset_cached(key: str, spec_json: str) -> dict[str, Any]:
    from topomask.gt import build_dataset

    spec = json.loads(spec_json)
    logs = spec["logs"]
    if spec["source"] == "synth":
        from topomask.synth import config_hash, generate_world, make_config

        world_cfg = make_config(spec["preset"], seed=spec["world_seed"], **spec.get("world", {}))
        root = Path(spec["root"]) if spec["root"] else Path(spec["cache_dir"]) / "synth" / config_hash(world_cfg)
        logs = str(generate_world(world_cfg, out=root, progress=True))
    out = Path(spec["cache_dir"]) / "gt" / digest({"logs": logs, "zones": spec.get("zones")}) / spec["range"]
    if global_rank() != 0:
        return _prepared_by_rank_zero(out, spec["split"], logs)
    result = build_dataset(logs, out, range_name=spec["range"], split=spec["split"], zones=spec.get("zones"),
                           split_json=spec.get("release_file"), workers=1, progress=True)
    if "val" not in result.collections or "train" not in result.collections:
        raise ValueError(f"{out}: split {spec['split']} has no {'val' if 'train' in result.collections else 'train'} "
                         f"frames (log counts {result.split.counts()})")
    overlap = result.split.overlap
    return {
        **{part: str(path) for part, path in result.collections.items()},
        "data_root": str(Path(logs).resolve()),
        "stats": {
            "overlap_5m": overlap.get("val"),
            "shared_cities": overlap.get("val_in_train_cities"),
            "focus": result.split.focus,
            "n_val": overlap.get("val_keyframes"),
            "n_train_logs": result.split.counts()["train"],
            "n_val_logs": result.split.counts()["val"],
        },
    }


def _prepared_by_rank_zero(out: Path, split: str, logs: str) -> dict[str, Any]:
    """The train / val collections that rank 0's prepare wrote under ``out``, for a DDP rank > 0: read, never
    rebuilt (``build_dataset`` rewrites the manifest, data dict and collections even when every log is done).
    No split statistics: only rank 0 records them."""
    paths = {part: out / f"data_dict_{split}_{part}.pkl" for part in ("train", "val")}
    missing = [str(path) for path in paths.values() if not path.is_file()]
    if missing:
        raise FileNotFoundError(f"DDP rank {global_rank()}: the collections rank 0 prepares are missing: {missing}")
    return {"train": str(paths["train"]), "val": str(paths["val"]), "data_root": str(Path(logs).resolve()),
            "stats": {}}


def _release_cache(root: str, cache_dir: str) -> tuple[Any, str, Path]:
    """``(layout, identity digest, cache folder <cache>/openlane_v2/<identity>)`` of the OpenLane-V2 release at
    ``root`` (:func:`topomask.gt.release.detect_layout`, :func:`topomask.harness.data_identity.release_identity`)."""
    from topomask.gt.release import detect_layout
    from topomask.harness.data_identity import release_identity

    layout = detect_layout(root)
    identity = digest(release_identity("openlane_v2", layout.root))
    return layout, identity, Path(cache_dir) / "openlane_v2" / identity


@lru_cache(maxsize=8)
def _openlane_v2_dataset(root: str, cache_dir: str, split: str, release_file: str | None) -> dict[str, Any]:
    """The train / val collections of an OpenLane-V2 release (:mod:`topomask.gt.release`): the official split
    (the release's own pickles, or its info tree collected into ``<cache>/openlane_v2/<identity>/``), or the
    geographic re-split of ``release_file``, written once under ``<cache>/openlane_v2/<identity>/splits/<key>/``
    (its split statistics in ``split_stats.json``, written last)."""
    from topomask.gt import write_collection
    from topomask.gt.release import release_collections, resplit
    from topomask.harness.data_identity import file_identity
    from topomask.io import write_json_atomic

    layout, identity, cache = _release_cache(root, cache_dir)
    if release_file is None:
        paths = release_collections(layout, ("train", "val"), cache, identity)
        return {"train": str(paths["train"]), "val": str(paths["val"]), "data_root": str(layout.root),
                "stats": {"release_layout": layout.kind, "split_source": "official"}}
    out = cache / "splits" / digest({"split": split, "file": file_identity(release_file)})
    stats_path = out / "split_stats.json"
    if not stats_path.is_file():
        collections, split_stats = resplit(release_collections(layout, layout.parts, cache, identity), release_file,
                                           split)
        for part in ("train", "val"):
            if not collections.get(part):
                raise ValueError(f"split.release_file={release_file}: split {split} has no {part} frames")
        for part, frames in collections.items():
            write_collection(out / f"data_dict_{split}_{part}.pkl", frames)
        write_json_atomic(stats_path, split_stats)
    split_stats = json.loads(stats_path.read_text())
    stats = {"release_layout": layout.kind, "split_source": str(release_file),
             "n_train_segments": split_stats["parts"]["train"]["segments"],
             "n_val_segments": split_stats["parts"]["val"]["segments"], "from_release": split_stats["from_release"]}
    built = {part: str(out / f"data_dict_{split}_{part}.pkl") for part in split_stats["parts"]}
    return {**built, "data_root": str(layout.root), "stats": stats}


def split_file(cfg: DictConfig) -> str | None:
    """The split JSON ``cfg`` re-splits its data with (:func:`topomask.gt.release.split_file_for`:
    ``split.release_file``, else ``data.split_dir``'s file for a geographic split), or ``None``."""
    from topomask.gt.release import split_file_for

    return split_file_for(str(cfg.split.name), cfg.split.get("release_file"), cfg.data.get("split_dir"))


def te_enabled(cfg: DictConfig) -> bool:
    """Whether ``cfg`` trains the traffic-element branch (``te.enabled``; ``te=auto`` resolves it from the data)."""
    te = cfg.get("te")
    return bool(te is not None and te.get("enabled"))


def _world_overrides(cfg: DictConfig) -> dict[str, Any]:
    """The synthetic world's config beyond preset and seed: traffic elements exactly when the branch is on (a
    lane-only run reads the lane-only world, byte for byte the one it read before traffic elements existed), and
    the fields of the optional ``data.world`` node (:class:`topomask.synth.WorldConfig` field names, e.g.
    ``first_city``: the pre-training world of ``bev.weights=synthetic``, :mod:`topomask.harness.pretrain`)."""
    overrides: dict[str, Any] = {"traffic_elements": True} if te_enabled(cfg) else {}
    world = cfg.data.get("world")
    if world:
        overrides.update(OmegaConf.to_container(world, resolve=True))
    return overrides


def world_config(cfg: DictConfig) -> Any:
    """The :class:`topomask.synth.WorldConfig` of ``cfg``'s synthetic data (``data.preset``, ``data.world_seed``)."""
    from topomask.synth import make_config

    return make_config(cfg.data.preset, seed=int(cfg.data.world_seed), **_world_overrides(cfg))


def dataset(cfg: DictConfig) -> dict[str, Any]:
    """Build or reuse the OpenLane-V2 collections of ``cfg``: train / val pickle paths, data root, stats."""
    data = cfg.data
    if data.source == "openlane_v2":
        return _openlane_v2_dataset(str(data.root), str(data.cache_dir), str(cfg.split.name), split_file(cfg))
    spec = {
        "source": data.source, "logs": data.get("root") if data.source == "av2" else None,
        "preset": data.get("preset"), "world_seed": data.get("world_seed"), "root": data.get("root"),
        "cache_dir": data.cache_dir, "range": cfg.range.name, "split": cfg.split.name,
        "zones": data.get("zones"), "release_file": cfg.split.get("release_file"),
    }
    if data.source == "synth" and _world_overrides(cfg):
        spec["world"] = _world_overrides(cfg)
    spec_json = json.dumps(spec, sort_keys=True)
    return _dataset_cached(digest(spec), spec_json)


def fingerprint(cfg: DictConfig) -> str:
    """Identity of the data beyond its config: GT generator version; for the synthetic world its config hash
    (which carries the world generator's version); for real data the release on disk
    (:func:`topomask.harness.data_identity.release_identity`: root and file metadata); and a split file's
    path and metadata (:func:`split_file`, :func:`topomask.harness.data_identity.file_identity`) where one is
    used. Part of the training and data hashes, so a new world, GT version or release never reuses runs made on
    another."""
    from topomask.gt.build import GT_VERSION

    view: dict[str, Any] = {"gt_version": GT_VERSION, "world": None}
    if cfg.data.source == "synth":
        from topomask.synth import config_hash

        view["world"] = config_hash(world_config(cfg))
    elif cfg.data.source in ("openlane_v2", "av2"):
        from topomask.harness.data_identity import release_identity

        unset = OmegaConf.is_missing(cfg.data, "root")  # data.root=??? fails where the data is read
        view["release"] = None if unset else release_identity(cfg.data.source, cfg.data.root)
    used = split_file(cfg)
    if used is not None:
        from topomask.harness.data_identity import file_identity

        view["split_file"] = file_identity(used)
    return digest(view)


def prepare(cfg: DictConfig) -> dict[str, Any]:
    """Build / reuse the data; the split statistics (overlap of val with train within 5 m, share of val
    keyframes in train cities, counts) and the split's evaluation focus (text)."""
    built = dataset(cfg)
    stats = dict(built["stats"])
    from topomask.gt import read_collection

    stats["n_train"] = len(read_collection(built["train"]))
    stats["n_val"] = len(read_collection(built["val"]))
    return stats


def _with_lane_key(collection: dict[Any, Any], representation: str) -> dict[Any, Any]:
    """``collection`` with lane dividers as the lane key (no lane-lane or lane-TE topology) when asked, in
    place (``topology_lcte`` resized to the dividers too, else the evaluator rejects its shape)."""
    if representation == "lane_divider":
        for frame in collection.values():
            ann = frame["annotation"]
            ann["lane_centerline"] = ann.get("lane_divider", [])
            lanes = len(ann["lane_centerline"])
            ann["topology_lclc"] = np.zeros((lanes, lanes), dtype=np.int8)
            ann["topology_lcte"] = np.zeros((lanes, len(ann.get("traffic_element", []))), dtype=np.int8)
    return collection


def _cities(cfg: DictConfig) -> dict[str, str] | None:
    """``read_collection``'s ``cities`` for ``cfg``'s data: an OpenLane-V2 release's frames carry no city (the
    retrieval baseline then searches all training frames as one city, ``UNKNOWN``); ours carry theirs."""
    return {} if cfg.data.source == "openlane_v2" else None


def ground_truth(cfg: DictConfig) -> dict[Any, Any]:
    """The val collection (OpenLane-V2 GT dict) of ``cfg``, with lane dividers as the lane key if asked."""
    from topomask.gt import read_collection

    return _with_lane_key(read_collection(dataset(cfg)["val"], _cities(cfg)), cfg.data.representation)


@lru_cache(maxsize=1)
def _train_collection(path: str, representation: str, fill_city: bool = False) -> dict[Any, Any]:
    from topomask.gt import read_collection

    return _with_lane_key(read_collection(path, {} if fill_city else None), representation)


def _baseline_settings(cfg: DictConfig, name: str) -> dict[str, Any]:
    node = (cfg.get("baselines") or {}).get(name) or {}
    return OmegaConf.to_container(node, resolve=True) if isinstance(node, DictConfig) else dict(node)


def constant_choice(cfg: DictConfig) -> Any:
    """The constant baseline's lane set for ``cfg``'s training frames (:func:`topomask.baselines.search_constant`),
    searched once per dataset and cached next to the GT collections:
    ``<gt dir>/baselines/constant-<key>.json``, keyed by the data key (data, split, range, representation,
    data fingerprint), the search settings ``baselines.constant`` and ``BASELINE_VERSION``."""
    from topomask.baselines import BASELINE_VERSION, ConstantChoice, search_constant
    from topomask.harness.jobs import data_key
    from topomask.io import write_json_atomic

    settings = {"candidates": 64, "scored_frames": 128, "topology": "v1.1"} | _baseline_settings(cfg, "constant")
    built = dataset(cfg)
    key = digest({"data": data_key(cfg), "settings": settings, "version": BASELINE_VERSION})
    path = Path(built["train"]).parent / "baselines" / f"constant-{key}.json"
    if path.is_file():
        return ConstantChoice.from_json(json.loads(path.read_text()))
    train = _train_collection(built["train"], cfg.data.representation, _cities(cfg) is not None)
    choice = search_constant(train, candidates=int(settings["candidates"]),
                             scored_frames=int(settings["scored_frames"]), topology=str(settings["topology"]))
    write_json_atomic(path, choice.to_json(), indent=None)
    return choice


def baselines(gt: Mapping[Any, Any], baseline_type: str, cfg: DictConfig) -> dict[str, Any]:
    """The submission of one baseline (``empty`` | ``constant`` | ``retrieval``, :mod:`topomask.baselines`)
    for the frames of ``gt`` (the ``ground_truth`` builder's frames, lane key already swapped; the training
    frames get the same swap). Raises :class:`topomask.baselines.BaselineUnavailable` where the data cannot give
    it."""
    from topomask.baselines import BASELINE_TYPES, constant_submission, empty_submission, retrieval_submission
    from topomask.gt.ranges import get_range

    if baseline_type == "empty":
        return empty_submission(gt)
    if baseline_type == "constant":
        return constant_submission(gt, constant_choice(cfg))
    if baseline_type == "retrieval":
        settings = _baseline_settings(cfg, "retrieval")
        train = _train_collection(dataset(cfg)["train"], cfg.data.representation, _cities(cfg) is not None)
        return retrieval_submission(gt, train, get_range(cfg.range.name),
                                    heading_weight_m=float(settings.get("heading_weight_m", 0.0)))
    raise ValueError(f"baselines.types: unknown baseline {baseline_type!r}; valid: {list(BASELINE_TYPES)}")


# ------------------------------------------------------------------ model


def bev_grid(cfg: DictConfig) -> Any:
    return instantiate(cfg.bev.grid)


def datamodule(cfg: DictConfig, predict: tuple[Mapping[Any, Any], str] | None = None) -> Any:
    """The training / evaluation DataModule of ``cfg``: batch ``data.global_batch_size`` over all
    ``trainer.devices x trainer.num_nodes`` processes (checked here, before any data is built, to divide
    evenly), ``data.augment`` on the training images, shuffle and augmentation seeded by ``seed``. With
    ``predict=(frames, data root)`` its validation / predict loaders read those frames instead (``task=predict``;
    the training part is never loaded)."""
    from topomask.harness.batch import training_processes
    from topomask.lit.datamodule import OpenLaneV2DataModule, per_process_batch
    from topomask.lit.photometric import augment_from_name
    from topomask.model.bev import IMAGE_PREPROCESS
    from topomask.raster.targets import FG_BAND_PX, MASK_THICKNESS_PX

    global_batch = int(cfg.data.global_batch_size)
    per_process_batch(global_batch, training_processes(cfg.trainer))
    augment = augment_from_name(str(cfg.data.augment))
    if predict is None:
        built = dataset(cfg)
        train_frames, val_frames, data_root = built["train"], built["val"], built["data_root"]
    else:
        train_frames, (val_frames, data_root) = {}, predict
    targets = cfg.model.get("targets") or {}
    return OpenLaneV2DataModule(
        train_frames, val_frames, data_root, bev_grid(cfg), IMAGE_PREPROCESS[cfg.data.image_preprocess],
        cameras=list(cfg.sensor.cameras), use_lidar=bool(cfg.sensor.use_lidar),
        representation=cfg.data.representation, batch_size=global_batch, augment=augment,
        num_workers=int(cfg.data.num_workers), pin_memory=bool(cfg.data.pin_memory), seed=int(cfg.seed),
        mask_px=int(targets.get("mask_px", MASK_THICKNESS_PX)), band_px=float(targets.get("band_px", FG_BAND_PX)),
        traffic_elements=te_enabled(cfg), pooling_tables=loader_pooling_tables(cfg),
    )


def loader_pooling_tables(cfg: DictConfig) -> Any:
    """The :class:`~topomask.model.bev.PoolingTableBuilder` of ``cfg.bev`` when ``data.pooling_tables: loader``
    (the workers build each sample's table; the real-data sets, where one rig per log would thrash the encoder's
    cache), else ``None`` (the encoder builds and caches them: the synthetic worlds, a handful of rigs)."""
    where = str(cfg.data.get("pooling_tables", "model"))
    if where not in ("loader", "model"):
        raise ValueError(f"data.pooling_tables must be 'loader' or 'model', got {where!r}")
    if where == "model":
        return None
    from topomask.model.bev import PoolingTableBuilder
    from topomask.model.bev.encoder import encoder_depths

    bev = cfg.bev
    grid = bev_grid(cfg)
    depths = encoder_depths(grid, float(bev.depth_min), float(bev.depth_step),
                            None if bev.get("depth_max") is None else float(bev.depth_max))
    return PoolingTableBuilder(depths, grid, int(bev.lift_stride))


def predict_frames(cfg: DictConfig, part: str) -> tuple[dict[Any, Any], str]:
    """``(collection, data root)`` of ``part`` (train | val | test) for ``task=predict``: on ``data=openlane_v2``
    with the official split the release's own part (its pickle, else its info tree collected; test frames carry
    no annotation), otherwise the part of ``cfg``'s split (a re-split's or a built dataset's).

    Raises:
        ValueError: the data has no such part (the message lists the parts it has).
    """
    from topomask.gt import read_collection

    data = cfg.data
    if data.source == "openlane_v2" and split_file(cfg) is None:
        from topomask.gt.release import release_collections

        layout, identity, cache = _release_cache(str(data.root), str(data.cache_dir))
        if part not in layout.parts:
            raise ValueError(f"predict.split={part}: the release at data.root={layout.root} has no {part} part "
                             f"(it has {list(layout.parts)})")
        path = release_collections(layout, (part,), cache, identity)[part]
        return read_collection(path, {}), str(layout.root)
    built = dataset(cfg)
    if part not in built:
        parts = [p for p in ("train", "val", "test") if p in built]
        raise ValueError(f"predict.split={part}: split {cfg.split.name} of data={data.name} has no {part} part "
                         f"(it has {parts})")
    return read_collection(built[part], _cities(cfg)), built["data_root"]


def predict_datamodule(cfg: DictConfig, part: str) -> tuple[Any, list[Any]]:
    """The DataModule whose predict loader yields ``part``'s frames (:func:`predict_frames`), and their keys."""
    frames, data_root = predict_frames(cfg, part)
    if not frames:
        raise ValueError(f"predict.split={part}: the {part} part of data={cfg.data.name} holds no frames")
    return datamodule(cfg, predict=(frames, data_root)), list(frames)


def module(cfg: DictConfig) -> Any:
    from topomask.lit.factory import module_from_config

    encoder = instantiate(cfg.bev)
    return module_from_config(OmegaConf.to_container(cfg, resolve=True), bev_encoder=encoder)


# ------------------------------------------------------------------ decode / evaluate


def decode(raw: Mapping[Any, Mapping[str, Any]], output_type: str, decode: Mapping[str, Any], cfg: DictConfig) -> dict:
    """OpenLane-V2 submission of every frame for one output type, decoded exactly as validation does
    (:func:`topomask.lit.predictions.submission`: a query is submitted when its decoded path is valid,
    with its class confidence; ``topology_lclc`` holds the successor probabilities among the
    submitted queries)."""
    from topomask.lit.predictions import decode_options, submission

    options, use_offset, use_height = decode_options(decode)
    return submission(raw, bev_grid(cfg), output_type, options, use_offset, use_height)


def evaluate(gt: Any, pred: Any, topology: str, range_name: str | None = None) -> dict[str, Any]:
    """The OpenLane-V2 metrics of ``pred`` in the ``topology`` mode, plus ``IoU_lane`` (the lane-raster IoU of
    :mod:`topomask.metrics.raster_iou`, graded where DET_l is still 0) when ``range_name`` is given."""
    from topomask.metrics import evaluate as evaluate_metrics
    from topomask.metrics.raster_iou import lane_raster_iou, raster_iou_grid

    result = dict(evaluate_metrics(gt, pred, topology=topology))
    if range_name is not None:
        result["IoU_lane"] = lane_raster_iou(gt, pred, raster_iou_grid(range_name))
    return result
