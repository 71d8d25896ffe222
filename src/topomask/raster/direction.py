"""Quad-direction labels (TopoMaskV2 / TopoMaskV3 §3): which way a centerline flows on the BEV grid.

Each centerline gets one of four classes by a majority vote over its steps (consecutive points):

* ``UP`` (0): the step mostly increases x (forward), ``|dx| >= |dy|`` and ``dx > 0``;
* ``DOWN`` (1): ``|dx| >= |dy|`` and ``dx < 0``;
* ``LEFT`` (2): the step mostly increases y (to the left), ``|dy| > |dx|`` and ``dy > 0``;
* ``RIGHT`` (3): ``|dy| > |dx|`` and ``dy < 0``.

A step exactly on a diagonal (``|dx| == |dy|``) votes for the x axis (the paper's vertical axis).
Zero-length steps do not vote. The paper says "ties are resolved using the angle between the
start and end points": on a tie for the most votes (or when no step votes at all) the label is
the class of the start-to-end vector itself, by the same rule as a step. So reversing a polyline
always swaps UP <-> DOWN and LEFT <-> RIGHT, except for a closed polyline (start == end) whose vote
is tied, which is labelled UP either way. The no-object class of the classifier is index 4.
"""

from __future__ import annotations

from enum import IntEnum

import numpy as np


class QuadDirection(IntEnum):
    """Quad-direction class indices (the classifier's logits are ``[UP, DOWN, LEFT, RIGHT, NO_OBJECT]``)."""

    UP = 0
    DOWN = 1
    LEFT = 2
    RIGHT = 3
    NO_OBJECT = 4

    @property
    def along_x(self) -> bool:
        """True for UP / DOWN, whose fits use x as the independent variable (y = f(x))."""
        return self in (QuadDirection.UP, QuadDirection.DOWN)


NUM_DIRECTIONS = 4


def step_directions(dxy: np.ndarray) -> np.ndarray:
    """Direction class of each step vector.

    Args:
        dxy: ``(..., 2)`` step vectors ``(dx, dy)`` in ego metres (any consistent unit).

    Returns:
        int64 ``(...)`` class in ``0..3``; ``-1`` for a zero-length step.
    """
    dxy = np.asarray(dxy, dtype=np.float64)
    dx, dy = dxy[..., 0], dxy[..., 1]
    along_x = np.abs(dx) >= np.abs(dy)
    cls = np.where(along_x, np.where(dx >= 0, QuadDirection.UP, QuadDirection.DOWN),
                   np.where(dy > 0, QuadDirection.LEFT, QuadDirection.RIGHT)).astype(np.int64)
    cls[(dx == 0) & (dy == 0)] = -1
    return cls


def quad_direction_labels(polylines: list[np.ndarray]) -> np.ndarray:
    """Quad-direction label of each polyline, vectorised over the frame.

    Args:
        polylines: L arrays ``(K_l, >=2)`` of ego-frame points in metres (only x and y are used).

    Returns:
        int64 ``(L,)`` labels in ``0..3`` (see the module docstring for the vote and the tie rule).
    """
    n = len(polylines)
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    steps = [np.diff(np.asarray(p, dtype=np.float64)[:, :2], axis=0) for p in polylines]
    owner = np.repeat(np.arange(n), [len(s) for s in steps])
    step_cls = step_directions(np.concatenate(steps, axis=0)) if len(owner) else np.zeros(0, np.int64)
    voting = step_cls >= 0
    votes = np.bincount(owner[voting] * NUM_DIRECTIONS + step_cls[voting], minlength=n * NUM_DIRECTIONS)
    votes = votes.reshape(n, NUM_DIRECTIONS)
    start_end = np.stack([np.asarray(p, dtype=np.float64)[-1, :2] - np.asarray(p, dtype=np.float64)[0, :2]
                          for p in polylines])
    by_angle = step_directions(start_end)
    by_angle[by_angle < 0] = QuadDirection.UP
    best = votes.max(axis=1)
    tied = (votes == best[:, None]).sum(axis=1) > 1
    return np.where(tied | (best == 0), by_angle, votes.argmax(axis=1)).astype(np.int64)
