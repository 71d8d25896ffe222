"""Reading AV2 feather tables with a schema check that names the log, the file and the column."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.feather as feather

from topomask.av2.errors import Av2FormatError


def read_columns(
    path: str | os.PathLike[str], columns: tuple[str, ...], log_id: str | None = None
) -> dict[str, np.ndarray]:
    """Read ``columns`` of a feather file as numpy arrays.

    Raises:
        Av2FormatError: the file is missing, unreadable, empty, or lacks a column.
    """
    path = Path(path)
    if not path.is_file():
        raise Av2FormatError("file not found", path=path, log_id=log_id)
    try:
        table = feather.read_table(path)
    except (pa.ArrowInvalid, OSError) as exc:
        raise Av2FormatError(f"not a readable feather file ({exc})", path=path, log_id=log_id) from exc
    missing = [c for c in columns if c not in table.column_names]
    if missing:
        raise Av2FormatError(
            f"missing column(s) {missing} (expected {list(columns)}, found {table.column_names})",
            path=path, log_id=log_id,
        )
    if table.num_rows == 0:
        raise Av2FormatError("table has no rows", path=path, log_id=log_id)
    return {c: table.column(c).to_numpy() for c in columns}
