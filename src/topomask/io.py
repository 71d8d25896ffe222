"""Atomic file writing: results are written to a temporary file and renamed into place.

A reader therefore sees either the old complete file or the new complete file, never a
half-written one, even if the writer is killed (SIGKILL) mid-write. Reading: :func:`load_pickle`.
"""

from __future__ import annotations

import gc
import json
import os
import pickle
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any, BinaryIO


def write_atomic(path: str | os.PathLike[str], write: Callable[[BinaryIO], None]) -> Path:
    """Call ``write(fh)`` on a temporary file next to ``path``, fsync it, then rename it to ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def write_bytes_atomic(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically."""
    return write_atomic(path, lambda fh: fh.write(data))


def write_json_atomic(path: str | os.PathLike[str], obj: Any, **kwargs: Any) -> Path:
    """Serialise ``obj`` as JSON (indent 1 unless given) and write it atomically."""
    kwargs.setdefault("indent", 1)
    return write_bytes_atomic(path, (json.dumps(obj, **kwargs) + "\n").encode())


def write_pickle_atomic(path: str | os.PathLike[str], obj: Any) -> Path:
    """Pickle ``obj`` (highest protocol) and write it atomically."""
    return write_atomic(path, lambda fh: pickle.dump(obj, fh, protocol=pickle.HIGHEST_PROTOCOL))


def load_pickle(fh: BinaryIO) -> Any:
    """``pickle.load(fh)`` with Python's cyclic garbage collector paused.

    Unpickling a collection or a submission allocates tens of thousands of dicts and lists, and every 700 of them
    start a collection that walks the process's other objects too (about 140,000 once numba is imported, over a
    million beside torch and Lightning): an 80-frame, 18 MB submission loaded in 0.12-0.15 s with the collector
    on and in 0.03 s paused, a 59 MB GT collection beside torch in 0.31 s and 0.19 s. Plain containers form no
    reference cycles, so nothing is left for the collector to find.
    """
    collecting = gc.isenabled()
    gc.disable()
    try:
        return pickle.load(fh)
    finally:
        if collecting:
            gc.enable()
