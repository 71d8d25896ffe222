"""The one error type the Argoverse 2 reader raises for malformed or missing files."""

from __future__ import annotations

import os
from pathlib import Path


class Av2FormatError(ValueError):
    """An AV2 file is missing or does not match the AV2 schema.

    The message always names the log and the file, then says what was expected, e.g.
    ``log 7fab2350-...: map/log_map_archive_....json: field 'lane_segments' missing (expected a dict of lanes)``.

    Attributes:
        log_id: the AV2 log id (the log folder's name), or ``None`` if unknown.
        path: the offending file or folder.
    """

    def __init__(self, message: str, *, path: str | os.PathLike[str], log_id: str | None = None) -> None:
        self.path = Path(path)
        self.log_id = log_id
        prefix = f"log {log_id}: " if log_id else ""
        super().__init__(f"{prefix}{self.path}: {message}")
