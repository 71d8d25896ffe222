"""Loading TopoMaskV3 checkpoints safely: ``torch.load(weights_only=True)`` and clear errors.

Lightning checkpoints of :class:`topomask.lit.module.TopoMaskModule` hold only tensors and plain
Python values (the module saves no hyper-parameter objects), so they load with ``weights_only=True``,
which never unpickles arbitrary code.
"""

from __future__ import annotations

import os
import pickle
import zipfile
from pathlib import Path
from typing import Any

import torch
from torch import nn


class CheckpointError(ValueError):
    """A checkpoint file is missing, truncated, corrupt or not a TopoMaskV3 checkpoint."""


def load_checkpoint(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The checkpoint dict at ``path`` on CPU, loaded with ``weights_only=True``.

    Raises:
        CheckpointError: naming the file, when it is absent, unreadable or has no ``state_dict``.
    """
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"checkpoint {path}: no such file")
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except (RuntimeError, EOFError, pickle.UnpicklingError, zipfile.BadZipFile, OSError, ValueError) as err:
        raise CheckpointError(f"checkpoint {path} is corrupt or truncated and cannot be read "
                              f"({type(err).__name__}: {str(err).splitlines()[0] if str(err) else ''})") from err
    if not isinstance(ckpt, dict) or not isinstance(ckpt.get("state_dict"), dict):
        raise CheckpointError(f"checkpoint {path}: expected a Lightning checkpoint dict with a 'state_dict' entry")
    return ckpt


def restore_weights(module: nn.Module, path: str | os.PathLike[str]) -> dict[str, Any]:
    """Load the weights of checkpoint ``path`` into ``module`` (strict); returns the checkpoint dict.

    Raises:
        CheckpointError: unreadable file, or weights that do not fit ``module`` (names the missing /
            unexpected keys, e.g. a checkpoint trained with other head switches).
    """
    ckpt = load_checkpoint(path)
    try:
        module.load_state_dict(ckpt["state_dict"], strict=True)
    except RuntimeError as err:
        raise CheckpointError(f"checkpoint {path} does not fit this model: {err}") from err
    return ckpt
