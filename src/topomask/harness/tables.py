"""Table specs and the records -> table pipeline behind ``python -m topomask.report``.

Each sweep file carries a ``report:`` block (a :class:`TableSpec`): which fields form the rows and
the columns, which records to keep, the labels and the highlighting. The table is a pure function
of the sweep's cells and their ``final_metrics.json`` records (DomainBed's ``collect_results``
pattern): every record is flattened to tidy rows (one per output type x topology mode x metric,
plus the cell's own fields such as split or τ), filtered, then averaged over seeds (mean, sample
std, count).

Baselines (output types ``empty`` / ``constant`` / ``retrieval`` of :mod:`topomask.baselines`) are
in the records beside the learned outputs but enter a table only where its spec asks for them
(``baselines: [...]``, or ``report --baselines``) and its rows have an ``output_type`` field: they
are then extra rows after the learned ones, whatever ``where`` says about ``output_type``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import pandas as pd
from omegaconf import DictConfig, OmegaConf

from topomask.baselines import BASELINE_TYPES
from topomask.harness.records import RunRecord
from topomask.harness.status import cell_record
from topomask.harness.sweeps import Cell

RECORD_FIELDS = ("output_type", "topology", "metric")


class MissingCellsError(RuntimeError):
    """Some cells of a table have no record yet."""


@dataclass(frozen=True)
class TableSpec:
    """The ``report:`` block of a sweep file.

    Attributes:
        name: output file stem (``reports/<name>.{csv,tex,md,png}``).
        caption: what the table shows (Markdown heading, figure title).
        paper_label: the paper's ``\\label`` of the table this sweep regenerates.
        rows / columns: tidy fields forming the row index and the (possibly nested) columns.
        fields: cell fields taken from the composed config, ``{field: "config.path"}`` or
            ``{field: "choice:<group>"}`` for a config-group choice.
        where: filters ``{field: value | [values]}`` on the tidy rows.
        order / labels: display order per field (``order["<f1>/<f2>"]`` orders multi-field rows by
            their joined values) and display labels per value.
        scale: ``{metric: factor}``; metrics default to x100 (fractions -> percent).
        decimals: ``{metric: digits}`` shown; metrics default to one decimal (counts: 0).
        highlight: ``best`` / ``second`` LaTeX commands (null to skip), ranked per column.
        group_rows_by: rank within groups of rows sharing these fields (e.g. split, range).
        lower_is_better: metrics where lower wins.
        relative_gain: optional ``{label, metric, over, base}`` column: percent gain of each row
            over the row with ``over == base`` in the same group.
        quoted: rows quoted from the paper, ``[{label, values: {"col/sub": number}}]``; shown
            below the measured rows, marked and never ranked.
        notes: extra footnote lines.
        baselines: baseline output types shown as extra rows after the learned ones (needs
            ``output_type`` in ``rows``); empty: baselines are left out.
        text_columns: tidy fields shown as text columns after the value columns, one value per row
            (e.g. a split's evaluation focus, a text statistic of its prepare record); never ranked.
    """

    name: str
    caption: str
    rows: tuple[str, ...]
    columns: tuple[str, ...]
    paper_label: str = ""
    fields: Mapping[str, str] = field(default_factory=dict)
    where: Mapping[str, Any] = field(default_factory=dict)
    order: Mapping[str, Sequence[Any]] = field(default_factory=dict)
    labels: Mapping[str, str] = field(default_factory=dict)
    scale: Mapping[str, float] = field(default_factory=dict)
    decimals: Mapping[str, int] = field(default_factory=dict)
    highlight: Mapping[str, str | None] = field(default_factory=lambda: {"best": "textbf", "second": "underline"})
    group_rows_by: tuple[str, ...] = ()
    lower_is_better: tuple[str, ...] = ()
    relative_gain: Mapping[str, str] | None = None
    quoted: tuple[Mapping[str, Any], ...] = ()
    notes: tuple[str, ...] = ()
    baselines: tuple[str, ...] = ()
    text_columns: tuple[str, ...] = ()

    @classmethod
    def from_config(cls, node: DictConfig | Mapping[str, Any], source: str) -> TableSpec:
        data = OmegaConf.to_container(node, resolve=False) if isinstance(node, DictConfig) else dict(node)
        for key in ("name", "caption", "rows", "columns"):
            if key not in data:
                fields = list(cls.__dataclass_fields__)
                raise ValueError(f"{source}: report.{key} is required (table spec fields: {fields})")
        unknown = set(data) - set(cls.__dataclass_fields__)
        if unknown:
            raise ValueError(f"{source}: unknown report field(s) {sorted(unknown)}")
        for key in ("rows", "columns", "group_rows_by", "lower_is_better", "quoted", "notes", "baselines",
                    "text_columns"):
            if key in data:
                value = data[key]
                data[key] = tuple([value] if isinstance(value, str) else value)
        return cls(**data).with_baselines(data.get("baselines", ()))

    def with_baselines(self, baselines: Sequence[str]) -> TableSpec:
        """This spec showing ``baselines`` as extra ``output_type`` rows (after the ordered learned rows,
        labelled "<Name> (baseline)" unless ``labels`` says otherwise)."""
        baselines = tuple(baselines)
        if not baselines:
            return replace(self, baselines=())
        unknown = [b for b in baselines if b not in BASELINE_TYPES]
        if unknown:
            raise ValueError(f"table {self.name}: unknown baselines {unknown}; valid: {list(BASELINE_TYPES)}")
        if "output_type" not in self.rows:
            raise ValueError(f"table {self.name}: baselines are output_type rows, but its rows are {list(self.rows)}")
        order = dict(self.order)
        order["output_type"] = [*[o for o in order.get("output_type", []) if o not in baselines], *baselines]
        labels = {b: f"{b.capitalize()} (baseline)" for b in baselines} | dict(self.labels)
        return replace(self, baselines=baselines, order=order, labels=labels)

    def label(self, value: Any) -> str:
        return str(self.labels.get(str(value), value))

    def metric_scale(self, metric: str) -> float:
        return float(self.scale.get(metric, 100.0))

    def metric_decimals(self, metric: Any) -> int:
        return int(self.decimals.get(str(metric), 1))


def cell_fields(spec: TableSpec, cell: Cell) -> dict[str, Any]:
    """The cell's own fields (split, τ, experiment, seed, ...) per ``spec.fields``."""
    out: dict[str, Any] = {"seed": cell.cfg.get("seed")}
    for name, path in spec.fields.items():
        if path.startswith("choice:"):
            out[name] = cell.choices.get(path.removeprefix("choice:"))
        else:
            out[name] = OmegaConf.select(cell.cfg, path, default=None)
    return out


DATA_LABELS: dict[str, str] = {
    "synthetic": "synthetic world",
    "synthetic_tiny": "tiny synthetic world",
    "openlane_v2": "OpenLane-V2",
    "av2_logs": "Argoverse 2 logs",
}
"""How a table's title names the data (``data.name``); another name is shown as it is."""


def _sensor_label(cfg: DictConfig) -> str | None:
    sensor = cfg.get("sensor")
    if sensor is None:
        return None
    return "camera + LiDAR" if sensor.get("use_lidar") else "camera"


def _range_label(cfg: DictConfig) -> str | None:
    x_m = OmegaConf.select(cfg, "range.x_m", default=None)
    return None if x_m is None else f"±{max(abs(float(v)) for v in x_m):g} m"


def setting(cells: Sequence[Cell]) -> str:
    """The setting every cell of a table ran in, read from the cells' resolved configs (not from the caption, which
    follows the paper's): the data, and for cells that train or score a model the sensors and the perception range
    (x half-extent, as the paper's captions give it), then the split; each only where all cells share it (what
    varies is one of the table's own axes). E.g. ``"synthetic world, camera + LiDAR, ±50 m, near split"``; a table
    of split statistics (every cell ``task=prepare``) states the data and split only. Empty for no cells."""
    if not cells:
        return ""
    models = any(cell.cfg.get("task") != "prepare" for cell in cells)
    parts: list[Callable[[DictConfig], str | None]] = [
        lambda cfg: DATA_LABELS.get(str(cfg.data.get("name")), str(cfg.data.get("name"))),
        *([_sensor_label, _range_label] if models else []),
        lambda cfg: f"{cfg.split.get('name')} split",
    ]
    shown = []
    for part in parts:
        values = {part(cell.cfg) for cell in cells}
        if len(values) == 1 and None not in values:
            shown.append(values.pop())
    return ", ".join(str(v) for v in shown)


def title(spec: TableSpec, cells: Sequence[Cell]) -> str:
    """A table's title: its caption, then (after a dash) the :func:`setting` its cells ran in."""
    where = setting(cells)
    return f"{spec.caption} — {where}" if where else spec.caption


def record_rows(metrics: Mapping[str, Any], kind: str) -> list[dict[str, Any]]:
    """Tidy rows of a record's metrics (train / eval: nested by output type and mode).

    A prepare record's numbers are its metrics; its text statistics (e.g. ``focus``) become fields of
    every one of its rows, for ``TableSpec.text_columns``.
    """
    if kind == "prepare":
        texts = {m: v for m, v in metrics.items() if isinstance(v, str)}
        return [texts | {"metric": m, "value": v} for m, v in metrics.items() if isinstance(v, (int, float, bool))]
    rows = []
    for output_type, modes in metrics.items():
        for mode, values in modes.items():
            for metric, value in values.items():
                rows.append({"output_type": output_type, "topology": mode, "metric": metric, "value": float(value)})
    return rows


def collect(spec: TableSpec, cells: Sequence[Cell], records: Sequence[RunRecord | None] | None = None
            ) -> tuple[pd.DataFrame, list[Cell]]:
    """Tidy frame of every record of ``cells`` that passes ``spec.where``, and the cells lacking one (``records``:
    the cells' records, in their order, where already read)."""
    rows: list[dict[str, Any]] = []
    missing: list[Cell] = []
    records = [cell_record(cell) for cell in cells] if records is None else records
    for cell, record in zip(cells, records, strict=True):
        if record is None:
            missing.append(cell)
            continue
        base = cell_fields(spec, cell)
        rows.extend(base | row for row in record_rows(record.metrics, record.kind))
    tidy = pd.DataFrame(rows)
    if not tidy.empty and "output_type" in tidy:
        shown = set(spec.baselines)
        tidy = tidy[~tidy["output_type"].isin([b for b in BASELINE_TYPES if b not in shown])]
    for key, wanted in spec.where.items():
        if tidy.empty:
            break
        if key not in tidy:
            raise ValueError(f"report.where: no field {key!r}; fields: {sorted(tidy.columns)}")
        values = list(wanted) if isinstance(wanted, (list, tuple)) else [wanted]
        if key == "output_type":
            values += list(spec.baselines)
        tidy = tidy[tidy[key].isin(values)]
    return tidy.reset_index(drop=True), missing


def absent_metrics(spec: TableSpec, tidy: pd.DataFrame) -> list[str]:
    """Metrics that ``spec.where`` names but no kept record has, in the order named.

    The evaluator gives ``DET_t``, ``TOP_lt`` and ``OLS`` only when the GT has traffic elements, so a table
    asking for them over lane-only records gets none: :func:`pivot` leaves such columns out rather than
    showing them empty, unless quoted rows fill them (:func:`quoted_values`), and the report says which.
    """
    wanted = spec.where.get("metric")
    if wanted is None:
        return []
    present = set(tidy["metric"]) if "metric" in tidy else set()
    return [m for m in ([wanted] if isinstance(wanted, str) else wanted) if m not in present]


def quoted_values(spec: TableSpec, field_name: str) -> list[Any]:
    """Values of column field ``field_name`` that the quoted rows give (their ``values`` keys, ``"col/sub"`` split
    at ``/``), within ``spec.where``, in order: such columns are kept even where no record has them, so a quoted
    row is shown whole and the measured cells beside it as missing."""
    if field_name not in spec.columns:
        return []
    level = list(spec.columns).index(field_name)
    wanted = spec.where.get(field_name)
    allowed = None if wanted is None else ({wanted} if isinstance(wanted, str) else set(wanted))
    found: list[Any] = []
    for quoted in spec.quoted:
        for key in quoted["values"]:
            parts = str(key).split("/")
            if len(parts) == len(spec.columns) and (allowed is None or parts[level] in allowed):
                found.append(parts[level])
    return list(dict.fromkeys(found))


def aggregate(spec: TableSpec, tidy: pd.DataFrame) -> pd.DataFrame:
    """Mean / std / n over seeds per (rows, columns) key, values scaled per metric; the text columns
    present in the records ride along as extra keys."""
    keys = list(spec.rows) + list(spec.columns)
    missing = [k for k in keys if k not in tidy.columns]
    if missing:
        raise ValueError(f"table {spec.name}: fields {missing} not in the records; fields: {sorted(tidy.columns)}")
    keys += [k for k in spec.text_columns if k in tidy.columns]
    scaled = tidy.copy()
    scaled["value"] = [v * spec.metric_scale(m) for v, m in zip(scaled["value"], scaled["metric"])]
    grouped = scaled.groupby(keys, sort=False, dropna=False)["value"]
    return grouped.agg(mean="mean", std="std", n="count").reset_index()


def _ordered(spec: TableSpec, field_name: str, present: Sequence[Any]) -> list[Any]:
    order = [v for v in spec.order.get(field_name, []) if v in set(present)]
    return order + [v for v in dict.fromkeys(present) if v not in order]


def expected_values(spec: TableSpec, cells: Sequence[Cell]) -> dict[str, list[Any]]:
    """Values each cell field takes over all cells (with or without a record), in cell order."""
    values: dict[str, list[Any]] = {}
    for cell in cells:
        for name, value in cell_fields(spec, cell).items():
            values.setdefault(name, [])
            if value not in values[name]:
                values[name].append(value)
    return values


def pivot(
    spec: TableSpec, agg: pd.DataFrame, expected: Mapping[str, Sequence[Any]] | None = None
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """(mean, std) tables: rows and columns in ``spec.order``, raw values (not labels).

    ``expected`` (from :func:`expected_values`) keeps rows / columns of cells without a record,
    shown as missing, instead of dropping them; so do the columns that quoted rows fill.
    """
    expected = expected or {}

    def present(name: str) -> list[Any]:
        return list(dict.fromkeys([*expected.get(name, []), *agg[name], *quoted_values(spec, name)]))

    tables = []
    for stat in ("mean", "std"):
        table = agg.pivot_table(index=list(spec.rows), columns=list(spec.columns), values=stat, aggfunc="first",
                                dropna=False, sort=False)
        row_order = pd.MultiIndex.from_product([_ordered(spec, f, present(f)) for f in spec.rows], names=spec.rows)
        col_order = pd.MultiIndex.from_product(
            [_ordered(spec, f, present(f)) for f in spec.columns], names=spec.columns
        )
        table = table.reindex(index=row_order if len(spec.rows) > 1 else row_order.get_level_values(0),
                              columns=col_order if len(spec.columns) > 1 else col_order.get_level_values(0))
        tables.append(table)
    mean, std = tables
    kept = set(agg.groupby(list(spec.rows), sort=False).size().index)
    if all(f in expected for f in spec.rows):
        kept |= set(row_order if len(spec.rows) > 1 else row_order.get_level_values(0))
    rows = [i for i in mean.index if i in kept]
    joined_order = spec.order.get("/".join(spec.rows))
    if joined_order and len(spec.rows) > 1:
        position = {key: n for n, key in enumerate(joined_order)}
        rows.sort(key=lambda i: position.get("/".join(map(str, i)), len(position)))
    mean = mean.loc[rows]
    std = std.loc[rows]
    if spec.relative_gain:
        mean, std = _with_relative_gain(spec, mean, std)
    return mean, std


def _with_relative_gain(spec: TableSpec, mean: pd.DataFrame, std: pd.DataFrame) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Append the percent gain of each row over its group's ``over == base`` row."""
    gain = dict(spec.relative_gain or {})
    over, base, metric, label = gain["over"], gain["base"], gain["metric"], gain["label"]
    level = list(spec.rows).index(over)
    values = []
    for index in mean.index:
        key = list(index) if isinstance(index, tuple) else [index]
        if key[level] == base:
            values.append(float("nan"))
            continue
        ref = tuple([*key[:level], base, *key[level + 1:]])
        ref_key = ref if len(ref) > 1 else ref[0]
        reference = mean.at[ref_key, metric] if ref_key in mean.index else float("nan")
        values.append(100.0 * (mean.at[index, metric] / reference - 1.0))
    mean = mean.copy()
    std = std.copy()
    mean[label] = values
    std[label] = float("nan")
    return mean, std


def row_texts(spec: TableSpec, agg: pd.DataFrame, index: pd.Index, missing: str = "--") -> pd.DataFrame:
    """``spec.text_columns`` per row of the pivoted table (``index``): the one value the row's records give,
    ``missing`` where they give none. Several different values for one row raise ``ValueError``."""
    rows = list(spec.rows)
    out = pd.DataFrame(missing, index=index, columns=list(spec.text_columns), dtype=object)
    for name in spec.text_columns:
        if name not in agg:
            continue
        for key, values in agg.groupby(rows, sort=False, dropna=False)[name]:
            found = sorted({str(v) for v in values if isinstance(v, str)})
            if len(found) > 1:
                raise ValueError(f"table {spec.name}: text column {name!r} has several values {found} in row {key}")
            row = key[0] if len(rows) == 1 and isinstance(key, tuple) else key
            if found and row in out.index:
                out.at[row, name] = found[0]
    return out
