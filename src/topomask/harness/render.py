"""Rendering of a pivoted table: booktabs LaTeX, Markdown, tidy CSV and a bar chart.

Values are already scaled (x100) by :mod:`topomask.harness.tables`; every cell shows one decimal,
``mean ± std`` when several seeds were aggregated, ``--`` when missing (``--allow-partial``).
Best and second best are ranked per column (within ``group_rows_by`` groups) on the values rounded
to the displayed precision with dense ranking, so visually tied cells share the style and the
next value is still underlined (``docs/reference/peer-codebases.md``, "Tables: ranking and LaTeX"). LaTeX is emitted
with pandas' Styler (``hrules=True``: booktabs rules) as a bare ``tabular``, so the paper's float,
``\\scalebox`` and caption stay hand-written.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from topomask.harness.tables import TableSpec

DECIMALS = 1
MISSING = "--"
QUOTED_MARK = "\\textsuperscript{\\dag}"
LATEX_LABELS = {
    "DET_l": "DET\\textsubscript{l}",
    "DET_l_ch": "DET\\textsubscript{l\\_ch}",
    "TOP_ll": "TOP\\textsubscript{ll}",
    "OLS_l": "OLS\\textsubscript{l}",
    "DET_t": "DET\\textsubscript{t}",
    "TOP_lt": "TOP\\textsubscript{lt}",
}


def _escape(text: str) -> str:
    out = text
    for char, repl in (("\\", "\\textbackslash{}"), ("&", "\\&"), ("%", "\\%"), ("$", "\\$"), ("#", "\\#"),
                       ("_", "\\_"), ("{", "\\{"), ("}", "\\}"), ("~", "\\textasciitilde{}"), ("^", "\\^{}")):
        out = out.replace(char, repl)
    out = out.replace("\\textbackslash\\{\\}", "\\textbackslash{}")
    return out.replace("±", "$\\pm$").replace("τ", "$\\tau$")


def _latex_label(spec: TableSpec, value: Any) -> str:
    key = str(value)
    if key in spec.labels:
        return _escape(spec.label(key))
    return LATEX_LABELS.get(key, _escape(key))


def _fmt(mean: float, std: float, latex: bool, decimals: int = DECIMALS) -> str:
    if mean is None or (isinstance(mean, float) and math.isnan(mean)):
        return MISSING
    text = f"{mean:.{decimals}f}"
    if std is not None and not (isinstance(std, float) and math.isnan(std)):
        text += (" $\\pm$ " if latex else " ± ") + f"{std:.{decimals}f}"
    return text


def _column_decimals(spec: TableSpec, mean: pd.DataFrame) -> list[int]:
    """Digits shown per column (``spec.decimals`` of the column's metric)."""
    metric_of = _column_metric(spec, mean)
    return [spec.metric_decimals(metric_of(column)) for column in mean.columns]


def ranks(spec: TableSpec, mean: pd.DataFrame) -> pd.DataFrame:
    """Dense rank (1 = best) per column, within row groups, on the values as shown (rounded to the
    column's decimals); NaN stays NaN."""
    rounded = mean.astype(float).round(dict(zip(mean.columns, _column_decimals(spec, mean))))
    metric_of = _column_metric(spec, mean)
    out = pd.DataFrame(np.nan, index=mean.index, columns=mean.columns)
    if spec.group_rows_by:
        levels = [list(spec.rows).index(f) for f in spec.group_rows_by]
        groups = rounded.groupby(level=levels, sort=False).groups.values()
    else:
        groups = [rounded.index]
    for column in rounded.columns:
        ascending = metric_of(column) in spec.lower_is_better
        for index in groups:
            out.loc[index, column] = rounded.loc[index, column].rank(method="dense", ascending=ascending)
    return out


def _column_metric(spec: TableSpec, mean: pd.DataFrame) -> Any:
    if "metric" in spec.columns:
        level = list(spec.columns).index("metric")
        return lambda column: column[level] if isinstance(column, tuple) else column
    metric = spec.where.get("metric")
    return lambda column: metric if isinstance(metric, str) else column


def _row_labels(spec: TableSpec, index: pd.Index, latex: bool) -> list[str]:
    """Row labels; a multi-field row takes ``labels["<v1>/<v2>"]`` when given, else joins the labels."""
    label = (lambda v: _latex_label(spec, v)) if latex else spec.label
    out = []
    for i in index:
        values = i if isinstance(i, tuple) else (i,)
        joined = "/".join(map(str, values))
        if len(values) > 1 and joined in spec.labels:
            out.append(_escape(spec.labels[joined]) if latex else spec.labels[joined])
        else:
            out.append(" / ".join(label(v) for v in values))
    return out


def _row_header(spec: TableSpec, latex: bool) -> str:
    joined = " / ".join(spec.rows)
    text = spec.labels.get(joined) or " / ".join(spec.label(f) for f in spec.rows)
    return _escape(text) if latex else text


def _quoted_rows(spec: TableSpec, columns: pd.Index) -> list[tuple[str, list[str]]]:
    rows = []
    for quoted in spec.quoted:
        values = quoted["values"]
        cells = []
        for column in columns:
            key = "/".join(map(str, column)) if isinstance(column, tuple) else str(column)
            value = values.get(key)
            cells.append(MISSING if value is None else f"{float(value):.{DECIMALS}f}")
        rows.append((str(quoted["label"]), cells))
    return rows


def _text_header(spec: TableSpec, name: str, columns: pd.Index, latex: bool) -> Any:
    """Header of text column ``name``: its label, padded to the depth of nested value columns."""
    label = _escape(spec.label(name)) if latex else spec.label(name)
    return (label, *[""] * (columns.nlevels - 1)) if isinstance(columns, pd.MultiIndex) else label


def to_latex(spec: TableSpec, mean: pd.DataFrame, std: pd.DataFrame, texts: pd.DataFrame | None = None) -> str:
    """A booktabs ``tabular``: best / second per column styled by ``spec.highlight``; ``texts`` (from
    :func:`topomask.harness.tables.row_texts`) become unranked columns after the values."""
    rank = ranks(spec, mean)
    digits = _column_decimals(spec, mean)
    body = pd.DataFrame(
        [[_fmt(mean.iat[i, j], std.iat[i, j], latex=True, decimals=digits[j]) for j in range(mean.shape[1])]
         for i in range(len(mean))],
        columns=_latex_columns(spec, mean.columns),
    )
    for name in [] if texts is None else texts.columns:
        body[_text_header(spec, name, body.columns, latex=True)] = [_escape(str(v)) for v in texts[name]]
    body.index = _row_labels(spec, mean.index, latex=True)
    quoted = _quoted_rows(spec, mean.columns)
    for label, cells in quoted:
        body.loc[_escape(label) + QUOTED_MARK] = cells + [MISSING] * (body.shape[1] - len(cells))
    commands = {1: spec.highlight.get("best"), 2: spec.highlight.get("second")}

    def style(column: pd.Series) -> list[str]:
        j = list(body.columns).index(column.name)
        out = []
        for i in range(len(body)):
            r = rank.iat[i, j] if i < len(rank) and j < rank.shape[1] else np.nan
            command = commands.get(int(r)) if not np.isnan(r) else None
            out.append(f"{command}:--rwrap;" if command else "")
        return out

    header = _row_header(spec, latex=True)
    styler = body.style.apply(style, axis=0)
    styler = styler.hide(names=True, axis="index").hide(names=True, axis="columns")
    latex = styler.to_latex(
        hrules=True,
        column_format="l" + "c" * body.shape[1],
        multicol_align="c",
    )
    latex = _put_row_header(latex, header, n_header_rows=body.columns.nlevels)
    if quoted:
        latex = _midrule_before(latex, len(mean))
    return latex


def _latex_columns(spec: TableSpec, columns: pd.Index) -> pd.Index:
    if isinstance(columns, pd.MultiIndex):
        tuples = [tuple(_latex_label(spec, v) for v in c) for c in columns]
        return pd.MultiIndex.from_tuples(tuples)
    return pd.Index([_latex_label(spec, c) for c in columns])


def _put_row_header(latex: str, header: str, n_header_rows: int) -> str:
    """Write the row-field name into the first cell of the last header row (Styler leaves it blank)."""
    lines = latex.splitlines()
    start = lines.index("\\toprule") + 1
    target = start + n_header_rows - 1
    if lines[target].startswith(" &") or lines[target].startswith("&"):
        lines[target] = header + " " + lines[target].lstrip()
    return "\n".join(lines) + "\n"


def _midrule_before(latex: str, n_measured: int) -> str:
    lines = latex.splitlines()
    first_body = lines.index("\\midrule") + 1
    lines.insert(first_body + n_measured, "\\midrule")
    return "\n".join(lines) + "\n"


def footnotes(spec: TableSpec) -> list[str]:
    notes = []
    best, second = spec.highlight.get("best"), spec.highlight.get("second")
    if best:
        styled = "bold = best" + (", underline = second-best" if second else "")
        notes.append(styled + " (per column; several seeds: mean ± std)")
    if spec.quoted:
        notes.append("† quoted from the paper (not measured by topomask, never ranked)")
    return notes + list(spec.notes)


def to_markdown(spec: TableSpec, mean: pd.DataFrame, std: pd.DataFrame, texts: pd.DataFrame | None = None,
                title: str | None = None) -> str:
    """A GitHub Markdown table: **best**, <u>second</u>, quoted rows marked †; ``texts`` (from
    :func:`topomask.harness.tables.row_texts`) become left-aligned, unranked columns after the values. Headed by
    ``title`` (:func:`topomask.harness.tables.title`: the caption and the cells' setting), else the caption."""
    rank = ranks(spec, mean)
    digits = _column_decimals(spec, mean)
    columns = [" / ".join(spec.label(v) for v in (c if isinstance(c, tuple) else (c,))) for c in mean.columns]
    text_names = [] if texts is None else list(texts.columns)
    header = _row_header(spec, latex=False)
    lines = [f"**{title or spec.caption}**" + (f" (paper: `{spec.paper_label}`)" if spec.paper_label else ""), ""]
    lines.append("| " + " | ".join([header, *columns, *(spec.label(n) for n in text_names)]) + " |")
    lines.append("|" + "---|" + "---:|" * len(columns) + "---|" * len(text_names))
    for i, label in enumerate(_row_labels(spec, mean.index, latex=False)):
        cells = []
        for j in range(mean.shape[1]):
            text = _fmt(mean.iat[i, j], std.iat[i, j], latex=False, decimals=digits[j])
            r = rank.iat[i, j]
            if r == 1 and spec.highlight.get("best"):
                text = f"**{text}**"
            elif r == 2 and spec.highlight.get("second"):
                text = f"<u>{text}</u>"
            cells.append(text)
        cells += [str(texts.iat[i, k]) for k in range(len(text_names))] if texts is not None else []
        lines.append("| " + " | ".join([label, *cells]) + " |")
    for label, cells in _quoted_rows(spec, mean.columns):
        lines.append("| " + " | ".join([f"{label} †", *cells, *[MISSING] * len(text_names)]) + " |")
    lines.append("")
    lines.extend(f"_{note}_  " for note in footnotes(spec))
    return "\n".join(lines) + "\n"


def head_and_legend(fig: Any, text: str, handles: list[Any], labels: list[str]) -> tuple[Any, Any]:
    """Title ``text`` and a legend of ``handles`` / ``labels`` at the top of ``fig``, each inside its width, then the
    panels laid out in the height left below them; returns the (title, legend) artists.

    The title is wrapped at the widest line that fits; the legend takes the most columns that fit (fewest rows),
    then as few as give the same number of rows (none half empty)."""
    renderer = fig.canvas.get_renderer()
    heading, top = _fitted_title(fig, text, renderer)
    to_figure = fig.transFigure.inverted()

    def place(ncols: int) -> tuple[Any, Any]:
        legend = fig.legend(handles, labels, fontsize=7, ncols=ncols, loc="upper center",
                            bbox_to_anchor=(0.5, top - 0.01), frameon=False)
        return legend, legend.get_window_extent(renderer).transformed(to_figure)

    count = max(len(labels), 1)
    for ncols in range(count, 0, -1):
        legend, box = place(ncols)
        if ncols == 1 or (box.x0 >= 0.0 and box.x1 <= 1.0):
            break
        legend.remove()
    balanced = math.ceil(count / math.ceil(count / ncols))
    if balanced != ncols:
        legend.remove()
        legend, box = place(balanced)
    fig.tight_layout(rect=(0, 0, 1, box.y0 - 0.01))
    return heading, legend


def _fitted_title(fig: Any, text: str, renderer: Any, fontsize: float = 9.0) -> tuple[Any, float]:
    """Put ``text`` at the top of the figure as its title, wrapped at the widest line length that fits the figure's
    width (10 characters at the least); returns the title and its bottom edge in figure coordinates (0 = bottom,
    1 = top). A figure text, not a ``suptitle``: ``tight_layout`` leaves room for a suptitle by itself, which would
    count the title twice below."""
    import textwrap

    for width in range(max(len(text), 10), 9, -1):
        heading = fig.text(0.5, 0.98, textwrap.fill(text, width), fontsize=fontsize, ha="center", va="top")
        box = heading.get_window_extent(renderer).transformed(fig.transFigure.inverted())
        if width == 10 or (box.x0 >= 0.0 and box.x1 <= 1.0):
            break
        heading.remove()
    return heading, float(box.y0)


def to_csv(agg: pd.DataFrame) -> str:
    """Tidy long format: one line per (row fields, column fields) with mean, std, n (x100 values)."""
    return agg.to_csv(index=False, float_format="%.4f")


def bar_chart(spec: TableSpec, mean: pd.DataFrame, std: pd.DataFrame, path: Path, description: str | None = None,
              title: str | None = None) -> Path:
    """Grouped bars: one group per column, one bar per measured row, std as error bars; ``description`` (e.g. the
    command and commits that made it) goes into the PNG's ``Description`` text chunk; ``title`` (default: the
    caption) heads the figure.

    Columns whose metrics have different scales (e.g. percentages next to keyframe counts) get one
    panel each with its own y axis, labelled by the scale. The title is wrapped and the legend given as many rows
    as it takes for both to fit inside the figure's width; the panels get the height left below them.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    metric_of = _column_metric(spec, mean)
    scales = [spec.metric_scale(metric_of(c)) for c in mean.columns]
    panels = [[j for j, s in enumerate(scales) if s == scale] for scale in dict.fromkeys(scales)]
    names = [" / ".join(spec.label(v) for v in (c if isinstance(c, tuple) else (c,))) for c in mean.columns]
    rows = _row_labels(spec, mean.index, latex=False)
    width = 0.8 / max(len(rows), 1)
    rotate = len(names) > 5 or max(len(c) for c in names) > 12
    label_room = 0.07 * max(len(c) for c in names) if rotate else 0.3
    fig, axes = plt.subplots(1, len(panels), squeeze=False, width_ratios=[len(p) for p in panels],
                             figsize=(max(4.0, 1.1 * len(names) + 2 * len(panels)), 3.2 + label_room))
    for ax, columns in zip(axes[0], panels):
        x = np.arange(len(columns))
        for i, label in enumerate(rows):
            values = mean.iloc[i, columns].to_numpy(dtype=float)
            errors = np.nan_to_num(std.iloc[i, columns].to_numpy(dtype=float))
            ax.bar(x + (i - (len(rows) - 1) / 2) * width, np.nan_to_num(values), width,
                   yerr=errors if errors.any() else None, label=label, capsize=2)
        ax.set_xticks(x, [names[j] for j in columns], rotation=30 if rotate else 0, ha="right" if rotate else "center")
        scale = scales[columns[0]]
        ax.set_ylabel("score (x100)" if scale == 100.0 else ("value" if scale == 1.0 else f"value (x{scale:g})"))
        ax.grid(axis="y", alpha=0.3)
    handles, labels = axes[0][0].get_legend_handles_labels()
    head_and_legend(fig, title or spec.caption, handles, labels)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120, metadata={"Description": description} if description else None)
    plt.close(fig)
    return path
