"""Fail-fast validation of a composed config, before any data is built or any model trained.

Every error names the offending key, what was given and the valid choices, e.g. an unknown split
or a Bezier-deformable-attention run without the Bezier head. Group options are read from the
config folders, so a new option file is a valid choice without code changes.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Final

from hydra.core.override_parser.overrides_parser import OverridesParser
from hydra.core.override_parser.types import Override, ValueType
from hydra.errors import HydraException
from omegaconf import DictConfig, OmegaConf

from topomask.harness.pretrain import SYNTHETIC_WEIGHTS, wants_pretraining
from topomask.harness.resolvers import CONF_DIR, SWEEPS_DIR

TASKS: Final[tuple[str, ...]] = ("train", "eval", "prepare", "predict", "pretrain")
SPLITS: Final[tuple[str, ...]] = ("original", "near", "farA", "farB", "farC")
RANGES: Final[tuple[str, ...]] = ("r50", "r100")
OUTPUT_TYPES: Final[tuple[str, ...]] = ("bezier", "mask", "fusion")
TOPOLOGY_MODES: Final[tuple[str, ...]] = ("v1.1", "remapped", "fixed")
PROPOSALS: Final[tuple[str, ...]] = ("none", "single", "multiple")
POSTPROCESS: Final[tuple[str, ...]] = ("none", "p2", "p3", "arc", "p3_arc", "p4_arc")
FIT_AXES: Final[tuple[str, ...]] = ("label", "principal")
REPRESENTATIONS: Final[tuple[str, ...]] = ("centerline", "lane_divider")
# Config groups each task needs. The groups the model builders read are listed in
# `pipeline.requires`; they are `optional` in run.yaml, so their absence is caught here instead of
# silently composing nothing.
_TRAINING_GROUPS: Final[tuple[str, ...]] = ("data", "split", "range", "output", "decode", "topology", "trainer")
TASK_GROUPS: Final[dict[str, tuple[str, ...]]] = {
    "prepare": ("data", "split", "range"),
    "eval": ("data", "split", "range", "output", "decode", "topology"),
    "train": _TRAINING_GROUPS,
    "pretrain": _TRAINING_GROUPS,  # the pre-training run is a training job
    "predict": ("data", "split", "range", "output", "decode"),
}
PREDICT_PARTS: Final[tuple[str, ...]] = ("train", "val", "test")
NEEDS_BEZIER_HEAD: Final[dict[str, str]] = {
    "attention": "bda",  # BDA samples around the previous layer's Bezier control points
    "matcher": "ml1m",  # ML1M adds a Bezier L1 matching cost
}


RENAMED: Final[dict[tuple[str, str], str]] = {
    ("model", "cpu"): "cpu_recipe",
    ("model", "tiny"): "tiny_recipe",
    ("trainer", "cpu"): "tiny_recipe",
    ("bev", "tiny"): "resnet18",
}
"""Config-group options that were renamed, ``{(group, old option): new option}``: each word of a choice names one
thing (``cpu`` and ``tiny`` name the recipes ``recipe=cpu`` / ``recipe=tiny``; a recipe's own parts carry its name
with ``_recipe``; the BEV encoder both CPU recipes share is named for its backbone). The files were renamed, not
their contents, so every training hash stayed the same."""


ARCH_GROUP: Final[str] = "arch"
"""The architecture presets (``conf/arch``): each pins attention / matcher / heads / output options."""


class ConfigError(ValueError):
    """The composed config is invalid; the message says which key and what is valid."""


def group_options(group: str) -> list[str]:
    """Option names of config group ``group`` (``conf/<group>/*.yaml``; ``sweeps/*.yaml``)."""
    folder = SWEEPS_DIR if group == "sweeps" else CONF_DIR / group
    return sorted(p.stem for p in Path(folder).glob("*.yaml"))


def check_renamed(arguments: Iterable[str]) -> None:
    """Refuse, in one line that names the new option, a command-line override that selects a renamed option.

    Hydra stops at an option it cannot find before any validation runs (``Could not find 'model/cpu'``), so this
    runs on the arguments before Hydra composes: ``model=cpu``, ``+model=cpu``, sweeps such as ``model=cpu,paper``
    or ``model=choice(tiny,paper)``. Arguments that are flags (``-m``) or no override are left to Hydra.

    Args:
        arguments: command-line arguments (``sys.argv[1:]``) or sweep-file params as ``key=value`` strings.

    Raises:
        ConfigError: ``model=cpu was renamed model=cpu_recipe`` for the first renamed option found.
    """
    parser = OverridesParser.create()
    parsed = []
    for argument in arguments:
        if argument.startswith("-") or "=" not in argument:
            continue
        try:
            parsed.append(parser.parse_override(argument))
        except HydraException:
            continue  # Hydra reports a malformed override itself
    check_renamed_overrides(parsed)


def check_renamed_overrides(overrides: Iterable[Override]) -> None:
    """:func:`check_renamed` on overrides Hydra's parser already made (a sweep's expansion parses them once)."""
    for override in overrides:
        if override.is_delete() or override.is_hydra_override():
            continue
        if override.is_sweep_override():
            if not override.is_discrete_sweep() or override.value_type == ValueType.GLOB_CHOICE_SWEEP:
                continue  # a glob matches option files, and the old names have none
            values = list(override.sweep_string_iterator())
        else:
            values = [override.value()]
        group = override.key_or_group
        for value in values:
            new = RENAMED.get((group, str(value)))
            if new is not None:
                raise ConfigError(f"{group}={value} was renamed {group}={new}")


def _choice_error(key: str, value: object, valid: list[str] | tuple[str, ...]) -> ConfigError:
    return ConfigError(f"{key}={value!r} is not a valid choice; valid choices: {', '.join(map(str, valid))}")


def _check_in(key: str, value: object, valid: tuple[str, ...]) -> None:
    if value not in valid:
        raise _choice_error(key, value, valid)


def bezier_head_enabled(cfg: DictConfig) -> bool | None:
    """``heads.bezier`` when the heads config is present, else None (unknown)."""
    heads = cfg.get("heads")
    if heads is None or "bezier" not in heads:
        return None
    return bool(heads.bezier)


def validate(cfg: DictConfig, choices: Mapping[str, str | None]) -> None:
    """Raise :class:`ConfigError` on the first problem in ``cfg``.

    Args:
        cfg: the composed (unresolved or resolved) job config.
        choices: the selected option per config group (``HydraConfig.get().runtime.choices``).
    """
    _check_in("task", cfg.get("task"), TASKS)
    task = cfg.task
    groups = list(TASK_GROUPS[task])
    if task in ("train", "pretrain"):
        groups += list(cfg.pipeline.get("requires") or [])
    if task == "pretrain" and not wants_pretraining(cfg):
        raise ConfigError(f"task=pretrain makes the start of bev.weights={SYNTHETIC_WEIGHTS}, but bev.weights="
                          f"{(cfg.get('bev') or {}).get('weights')!r}: add bev.weights={SYNTHETIC_WEIGHTS}")
    for group in groups:
        selected = choices.get(group)
        options = group_options(group)
        if not options:
            raise ConfigError(
                f"task={task} needs config group '{group}', but {CONF_DIR / group} has no options yet"
            )
        if selected is None or selected not in options or group not in cfg:
            raise _choice_error(group, selected, options)
    for key in ("root",):
        if key in list(cfg.data) and OmegaConf.is_missing(cfg.data, key):
            raise ConfigError(
                f"data.{key} is required for data={choices.get('data')}: pass data.{key}=/path/to/the/dataset"
            )
    _check_in("split.name", cfg.split.get("name"), SPLITS)
    _check_in("range.name", cfg.range.get("name"), RANGES)
    _check_in("data.representation", cfg.data.get("representation"), REPRESENTATIONS)
    if cfg.data.get("source") == "openlane_v2":
        _check_openlane_v2_release(cfg)
    _check_traffic_elements(cfg)
    if task == "prepare":
        return
    for output in cfg.output.types:
        _check_in("output.types[]", output, OUTPUT_TYPES)
    for mode in cfg.topology.modes:
        _check_in("topology.modes[]", mode, TOPOLOGY_MODES)
    _check_in("decode.proposals", cfg.decode.proposals, PROPOSALS)
    _check_in("decode.postprocess", cfg.decode.postprocess, POSTPROCESS)
    _check_arch(choices)
    _check_in("decode.fit_axis", cfg.decode.get("fit_axis", "label"), FIT_AXES)
    if task == "predict":
        _check_in("predict.split", (cfg.get("predict") or {}).get("split"), PREDICT_PARTS)
        _check_submission_meta(cfg)
    if not 0.0 < float(cfg.decode.tau) < 1.0:
        raise ConfigError(f"decode.tau={cfg.decode.tau!r} must lie in (0, 1)")
    if task == "train":
        _check_bezier_dependencies(cfg, choices)
        _check_checkpoint_cadence(cfg)


def _check_checkpoint_cadence(cfg: DictConfig) -> None:
    """At most one periodic cadence, each a positive step count or a non-negative number of minutes (Lightning's
    ModelCheckpoint refuses two; caught here, before any data is built)."""
    steps, minutes = cfg.get("checkpoint_every_n_steps"), cfg.get("checkpoint_every_minutes")
    if steps is not None and minutes is not None:
        raise ConfigError(f"checkpoint_every_n_steps={steps} and checkpoint_every_minutes={minutes}: set one, the "
                          "other null (recipe=paper checkpoints every 30 minutes and at each epoch's end)")
    if steps is not None and (not isinstance(steps, int) or steps < 1):
        raise ConfigError(f"checkpoint_every_n_steps={steps!r}: expected a positive number of steps or null")
    if minutes is not None and (isinstance(minutes, bool) or not isinstance(minutes, (int, float)) or minutes < 0):
        raise ConfigError(f"checkpoint_every_minutes={minutes!r}: expected a number of minutes >= 0 or null")


def _check_openlane_v2_release(cfg: DictConfig) -> None:
    """What the released OpenLane-V2 data cannot give (another range, LiDAR, a geographic split without the authors'
    split file), and a root that is no release, each refused in one line before any work.

    Its GT is released at +-50 m x +-25 m with no LiDAR; ``data=av2_logs`` builds the GT at any range and split
    from the AV2 sensor logs (LiDAR included), so those messages point there."""
    from topomask.gt.formats import OpenLaneFormatError, read_data_dict
    from topomask.gt.release import ReleaseLayoutError, detect_layout, split_file_for

    if cfg.range.get("name") != "r50":
        raise ConfigError(
            f"range={cfg.range.get('name')} on data=openlane_v2: the released OpenLane-V2 GT covers +-50 m x +-25 m "
            "only (range=r50); use data=av2_logs data.root=<AV2 sensor logs>, whose GT topomask.gt builds at any range")
    sensor = cfg.get("sensor")
    if sensor is not None and sensor.get("use_lidar"):
        raise ConfigError(
            f"sensor={sensor.get('name')} on data=openlane_v2: OpenLane-V2 ships no LiDAR; use sensor=camera, or "
            "data=av2_logs data.root=<AV2 sensor logs> (the AV2 logs carry the LiDAR sweeps)")
    split = cfg.split.get("name")
    release_file = split_file_for(str(split), cfg.split.get("release_file"), cfg.data.get("split_dir"))
    if split != "original" and release_file is None:
        raise ConfigError(
            f"split={split} on data=openlane_v2 needs the TopoMaskV3 authors' split JSON (data_dict format, "
            "{train|val|test: {segment: [frames]}}; data/Subset-A-<split>/data_dict_subset_A_<split>.json of "
            "artest08/OpenLane-V2, branch different_splits), passed as split.release_file=/path or as the folder "
            "of all four, data.split_dir=/path; or use data=av2_logs, whose GT topomask.gt builds for every split")
    if release_file is not None:
        try:
            parts = read_data_dict(release_file)
        except OpenLaneFormatError as err:
            raise ConfigError(f"split={split}: {err}") from None
        empty = [part for part in ("train", "val") if not parts.get(part)]
        if empty:
            raise ConfigError(f"split={split}: {release_file}: no {' / '.join(empty)} segments (expected "
                              "the data_dict format with train and val sections)")
    try:
        detect_layout(cfg.data.root)
    except ReleaseLayoutError as err:
        raise ConfigError(str(err)) from None


def _check_traffic_elements(cfg: DictConfig) -> None:
    """``te=on`` needs data that has traffic elements: the synthetic world (which then places them) or the
    OpenLane-V2 release (Subset A carries them); Argoverse 2 maps have none, so ``data=av2_logs`` is refused, and
    so is a lane-divider representation (traffic elements are associated with centerlines only)."""
    te = cfg.get("te")
    if te is None or not te.get("enabled"):
        return
    source = cfg.data.get("source")
    if source == "av2":
        raise ConfigError(
            f"te=on on data={cfg.data.get('name')}: Argoverse 2 maps carry no traffic elements, so its GT has none "
            "to train or score the traffic-element branch on; use te=off, or data=openlane_v2 (Subset A ships "
            "traffic-element GT) or data=synthetic (the embedded world places traffic lights and signs)")
    if cfg.data.get("representation") != "centerline":
        raise ConfigError(
            f"te=on with data.representation={cfg.data.get('representation')}: OpenLane-V2 associates traffic "
            "elements with centerlines only (topology_lcte); use data.representation=centerline or te=off")


def _check_submission_meta(cfg: DictConfig) -> None:
    """``task=predict`` writes test-server submissions: the devkit's ``check_results`` rejects one whose country is
    not ISO 3166, so ``submission.country`` must be one before the network runs."""
    from iso3166 import countries

    country = str((cfg.get("submission") or {}).get("country") or "")
    try:
        countries.get(country)
    except (KeyError, ValueError):
        raise ConfigError(f"submission.country={country!r}: task=predict needs an ISO 3166 country name or code "
                          "(the devkit's check_results rejects others), e.g. submission.country=DE") from None


def arch_pins(arch: str) -> dict[str, str]:
    """``{group: option}`` that ``conf/arch/<arch>.yaml`` selects with its ``override /<group>: <option>`` entries."""
    path = CONF_DIR / ARCH_GROUP / f"{arch}.yaml"
    if not path.is_file():
        raise _choice_error(ARCH_GROUP, arch, group_options(ARCH_GROUP))
    pins: dict[str, str] = {}
    for entry in OmegaConf.load(path).get("defaults") or []:
        for key, option in entry.items():
            pins[str(key).removeprefix("override").strip().lstrip("/")] = str(option)
    return pins


def _check_arch(choices: Mapping[str, str | None]) -> None:
    """An ``arch`` preset's groups must still hold its options: a later ``experiment`` or a command-line
    group override would otherwise train something else under the preset's name."""
    arch = choices.get(ARCH_GROUP)
    if arch is None:
        return
    pins = arch_pins(arch)
    if pins and choices.get("experiment") is not None:
        raise ConfigError(
            f"arch={arch} selects {', '.join(f'{g}={o}' for g, o in pins.items())}, but experiment="
            f"{choices['experiment']} selects those groups too; valid choices: arch=topomaskv3 with an experiment, "
            f"or arch={arch} without one"
        )
    for group, option in pins.items():
        if choices.get(group) != option:
            raise ConfigError(
                f"arch={arch} needs {group}={option}, but {group}={choices.get(group)} was selected; valid choices: "
                f"{group}={option}, or arch=topomaskv3 to choose {group} freely"
            )


def _check_bezier_dependencies(cfg: DictConfig, choices: Mapping[str, str | None]) -> None:
    bezier = bezier_head_enabled(cfg)
    if bezier is None or bezier:
        return
    for group, option in NEEDS_BEZIER_HEAD.items():
        if choices.get(group) == option:
            others = [o for o in group_options(group) if o != option]
            raise ConfigError(
                f"{group}={option} needs the Bezier head, but heads.bezier=false; "
                f"valid choices: heads.bezier=true, or {group}={'|'.join(others)}"
            )
    wants = [t for t in cfg.output.types if t in ("bezier", "fusion")]
    if wants:
        raise ConfigError(
            f"output types {wants} need the Bezier head, but heads.bezier=false; valid choices: "
            f"heads.bezier=true, or output=mask"
        )
