"""Which points lie in which of many nearly aligned oriented boxes: a column grid instead of a dense test.

The displaced copies of one grasp (:mod:`shared.grasping.robustness`) put a finger's swept box at ``C``
poses that differ by millimetres and a few degrees. Copy ``c``'s box is ``lo_c <= M_c (p - o_c) <= hi_c``
(``M_c`` (3, 3) rotation rows, ``o_c`` (3,) origin, object frame, metres). Testing every (point, copy)
pair costs ``V x C``, while a box holds a few percent of the points. :func:`copy_box_pairs` instead

1. expresses the points in a reference frame of the boxes (``y = M_r (p - o_r)``, third axis along the
   mean of the boxes' third axes) and sorts them into columns of a 2-D grid over ``y``'s first two
   axes, by ``y_2`` inside a column;
2. visits, per box, the columns under its bounding box in that frame, and bounds ``y_2`` inside
   each column by interval arithmetic on the box's three slabs (``y_c = A_c y + b_c``, the cell's
   ``y_0, y_1`` ranges), a conservative interval (margin ``_MARGIN``);
3. takes each column's points in that ``y_2`` interval by ``searchsorted`` and tests those candidate
   pairs exactly (the boxes' thinnest axis first), with the same elementwise arithmetic whatever the
   batch. The cell size is chosen from the boxes' extents, checked on a sample of them.

So the result is exactly the set of pairs a dense test with the same arithmetic finds (the tests compare).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

_MARGIN = 1e-9  # metres: the interval bounds are widened by this (rounding of the frame changes)
_MAX_COLUMNS = 1 << 16


def motion_coordinates(points: np.ndarray, M: np.ndarray, o: np.ndarray) -> np.ndarray:
    """``M (p - o)`` (P, 3) of points (P, 3) with per-pair rotations ``M`` (P, 3, 3) and origins (P, 3),
    written out elementwise so a pair gets the same bits in any batch."""
    d = points - o
    return d[:, 0:1] * M[:, :, 0] + d[:, 1:2] * M[:, :, 1] + d[:, 2:3] * M[:, :, 2]


class _Columns:
    """Points (V, 3) of frame ``y`` sorted into columns of cell size ``s`` over axes 0, 1 (then by y_2)."""

    def __init__(self, y: np.ndarray, s: float, ylo: np.ndarray, yhi: np.ndarray):
        """``ylo, yhi`` (3,): the smallest and largest coordinates of ``y``."""
        self.s = s
        self.g0 = ylo[:2]
        self.shape = np.floor((yhi[:2] - self.g0) / s).astype(int) + 1
        ij = np.minimum(np.floor((y[:, :2] - self.g0) / s).astype(int), self.shape - 1)
        col = ij[:, 0] * self.shape[1] + ij[:, 1]
        self.zmin = float(ylo[2])
        self.width = float(yhi[2]) - self.zmin + 1.0  # > the z span: keys of columns never overlap
        key = col * self.width + (y[:, 2] - self.zmin)
        self.order = np.argsort(key, kind="stable")
        self.key = key[self.order]

    def runs(self, col: np.ndarray, zlo: np.ndarray, zhi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Start and end (sorted positions) of the points of columns ``col`` with ``zlo <= y_2 <= zhi``."""
        span = self.width - 1.0
        base = col * self.width
        lo = base + np.clip(zlo - self.zmin, 0.0, span)
        hi = base + np.clip(zhi - self.zmin, 0.0, span)
        return np.searchsorted(self.key, lo, "left"), np.searchsorted(self.key, hi, "right")


def _cell_size(ext: np.ndarray) -> float:
    """Cell size for boxes whose bounding boxes in the grid frame have full cross extents ``ext``
    (B, 2): a third of their mean narrower extent, but at least enough for about 16 columns per box."""
    narrow = float(np.minimum(ext[:, 0], ext[:, 1]).mean())
    return max(narrow / 3.0, float(np.sqrt((ext[:, 0] * ext[:, 1]).mean() / 16.0)), 1e-4)


def _columns(y: np.ndarray, s: float, ylo: np.ndarray, yhi: np.ndarray) -> _Columns:
    """Columns of cell size ``s``, doubled until the grid has at most ``_MAX_COLUMNS`` columns."""
    span = yhi[:2] - ylo[:2]
    while np.prod(np.floor(span / s) + 1) > _MAX_COLUMNS:
        s *= 2.0
    return _Columns(y, s, ylo, yhi)


def _frame_boxes(A, b, lo, hi) -> tuple[np.ndarray, np.ndarray]:
    """Centre and half extents (B, 3) in frame ``y`` of the boxes ``lo <= A y + b <= hi``."""
    mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
    centre = np.einsum("cki,ck->ci", A, mid - b)  # A^T (mid - b)
    return centre, np.einsum("cki,ck->ci", np.abs(A), half) + _MARGIN


def _slab_coefficients(cols: _Columns, A, b, lo, hi, centre, ext) -> np.ndarray:
    """Per box (B, 4, 4): rows (the bounding box's z range, then the three slabs) of ``(di, dj, zl, zh)``
    such that every point of column ``(i, j)`` inside the box has ``zl + di i + dj j <= y_2 <= zh + di i
    + dj j`` (interval arithmetic over the cell; a slab nearly parallel to ``y_2`` is left out)."""
    s = cols.s
    K = np.zeros((len(A), 4, 4))
    K[:, 0, 2], K[:, 0, 3] = centre[:, 2] - ext[:, 2], centre[:, 2] + ext[:, 2]
    A0, A1, a = A[:, :, 0], A[:, :, 1], A[:, :, 2]  # (B, 3): slab k is A[k] . y + b[k]
    base = A0 * cols.g0[0] + A1 * cols.g0[1]
    lower = lo - b - _MARGIN - s * (np.maximum(A0, 0) + np.maximum(A1, 0)) - base  # - A0 s i - A1 s j
    upper = hi - b + _MARGIN - s * (np.minimum(A0, 0) + np.minimum(A1, 0)) - base
    tilted = np.abs(a) > 1e-6
    inv = np.where(tilted, 1.0 / np.where(tilted, a, 1.0), 0.0)
    z1, z2 = lower * inv, upper * inv
    K[:, 1:, 0] = -A0 * s * inv
    K[:, 1:, 1] = -A1 * s * inv
    K[:, 1:, 2] = np.where(tilted, np.minimum(z1, z2) - _MARGIN, -np.inf)
    K[:, 1:, 3] = np.where(tilted, np.maximum(z1, z2) + _MARGIN, np.inf)
    return K


def _copy_columns(cols: _Columns, A, b, lo, hi, centre, ext) -> tuple[np.ndarray, ...]:
    """(copy, column, zlo, zhi) of every column under each copy's box (in the reference frame ``y``; the
    boxes' centres and half extents there from :func:`_frame_boxes`)."""
    a0 = np.maximum(np.floor((centre[:, :2] - ext[:, :2] - cols.g0) / cols.s).astype(int), 0)
    a1 = np.minimum(np.floor((centre[:, :2] + ext[:, :2] - cols.g0) / cols.s).astype(int), cols.shape - 1)
    n = np.maximum(a1 - a0 + 1, 0)
    count = n[:, 0] * n[:, 1]
    ci = np.repeat(np.arange(len(A)), count)
    k = np.arange(int(count.sum())) - np.repeat(np.cumsum(count) - count, count)
    nj = np.maximum(n[:, 1], 1)[ci]
    i = a0[ci, 0] + k // nj
    j = a0[ci, 1] + k % nj
    K = _slab_coefficients(cols, A, b, lo, hi, centre, ext)
    zlo, zhi = K[ci, 0, 2], K[ci, 0, 3]
    fi, fj = i.astype(float), j.astype(float)
    for row in (1, 2, 3):
        lin = np.take(K[:, row, 0], ci) * fi + np.take(K[:, row, 1], ci) * fj
        zlo = np.maximum(zlo, np.take(K[:, row, 2], ci) + lin)
        zhi = np.minimum(zhi, np.take(K[:, row, 3], ci) + lin)
    keep = zlo <= zhi
    return ci[keep], (i * cols.shape[1] + j)[keep], zlo[keep], zhi[keep]


@dataclass
class _Plan:
    """The columns (cell size ``cols.s``) and per (box, column) runs of one grid choice."""

    cols: _Columns
    cc: np.ndarray
    start: np.ndarray
    end: np.ndarray

    @property
    def entries(self) -> int:
        return len(self.cc)

    @property
    def candidates(self) -> int:
        return int(np.maximum(self.end - self.start, 0).sum())

    def cost(self) -> float:
        """Relative work: a (box, column) entry costs about 2.5 candidate tests."""
        return 2.5 * self.entries + self.candidates


def _plan(cols: _Columns, A, b, lo, hi, centre, ext) -> _Plan:
    cc, col, zlo, zhi = _copy_columns(cols, A, b, lo, hi, centre, ext)
    start, end = cols.runs(col, zlo, zhi)
    return _Plan(cols, cc, start, end)


def _choose_columns(y: np.ndarray, s: float, boxes: tuple, sample: int = 48) -> _Columns:
    """Columns of cell size ``s``, or ``s / 2`` (``2 s``) when that costs less (:meth:`_Plan.cost`) on
    ``sample`` evenly spread boxes and ``s`` gives far more candidates (entries) than entries
    (candidates); ``s`` itself for few boxes."""
    ylo, yhi = y.min(axis=0), y.max(axis=0)
    cols = _columns(y, s, ylo, yhi)
    if len(boxes[0]) <= 2 * sample:
        return cols
    idx = np.linspace(0, len(boxes[0]) - 1, sample).astype(int)
    part = tuple(x[idx] for x in boxes)
    plan = _plan(cols, *part)
    if plan.candidates > 4 * plan.entries:
        other = _columns(y, s / 2, ylo, yhi)
    elif 2 * plan.candidates < plan.entries:
        other = _columns(y, 2 * s, ylo, yhi)
    else:
        return cols
    return other if _plan(other, *part).cost() < plan.cost() else cols


def copy_box_pairs(
    points: np.ndarray, M: np.ndarray, o: np.ndarray, lo: np.ndarray, hi: np.ndarray, pad=0.0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(copy, point) pairs with ``lo_c - pad_p <= M_c (p - o_c) <= hi_c + pad_p`` on all three axes.

    ``points`` (V, 3) object frame; ``M`` (C, 3, 3), ``o`` (C, 3) copy frames; ``lo, hi`` (3,) or (C, 3)
    metres; ``pad`` scalar or (V,) (points with a pad over twice the median are culled on their own).
    Returns ``(ci (P,), pi (P,), coordinates (P, 3))`` (in no particular order), the coordinates equal
    to :func:`motion_coordinates`'s.
    """
    points = np.asarray(points, dtype=float)
    C, V = len(M), len(points)
    lo = np.broadcast_to(np.asarray(lo, dtype=float), (C, 3))
    hi = np.broadcast_to(np.asarray(hi, dtype=float), (C, 3))
    padv = np.broadcast_to(np.asarray(pad, dtype=float), (V,))
    empty = np.zeros(0, dtype=int)
    if C == 0 or V == 0:
        return empty, empty, np.zeros((0, 3))
    cut = 2.0 * float(np.median(padv))
    if padv.max() > cut > 0:  # a few large pads would widen every box: those points go separately
        parts = [np.flatnonzero(padv <= cut), np.flatnonzero(padv > cut)]
        res = [_pairs(points[i], M, o, lo, hi, padv[i]) for i in parts]
        return (
            np.concatenate([r[0] for r in res]),
            np.concatenate([i[r[1]] for i, r in zip(parts, res, strict=True)]),
            np.concatenate([r[2] for r in res]),
        )
    return _pairs(points, M, o, lo, hi, padv)


def _pairs(points, M, o, lo, hi, padv) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`copy_box_pairs` of ``points`` (V, 3) with pads ``padv`` (V,), boxes ``lo, hi`` (C, 3)."""
    V = len(points)
    pmax = float(padv.max())
    Mr, orf = _reference_frame(M, o)
    y = motion_coordinates(points, np.broadcast_to(Mr, (V, 3, 3)), np.broadcast_to(orf, (V, 3)))
    lo_p, hi_p = lo - pmax, hi + pmax
    A = M @ Mr.T  # y_c = A_c y + b_c
    b = np.einsum("cij,cj->ci", M, orf - o)
    centre, ext = _frame_boxes(A, b, lo_p, hi_p)
    boxes = (A, b, lo_p, hi_p, centre, ext)
    plan = _plan(_choose_columns(y, _cell_size(2.0 * ext[:, :2]), boxes), *boxes)
    cols, cc, start, end = plan.cols, plan.cc, plan.start, plan.end
    count = np.maximum(end - start, 0)
    ci = np.repeat(cc, count)
    pos = np.arange(int(count.sum())) - np.repeat(np.cumsum(count) - count - start, count)
    return _exact_test(points, M, o, lo, hi, padv, ci, cols.order[pos])


def _reference_frame(M: np.ndarray, o: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotation (3, 3) and origin (3,) of the grid frame: third axis along the copies' mean third axis
    (their boxes are tilted least against it), first axis copy 0's made orthogonal to it."""
    z = M[:, 2].mean(axis=0)
    z = z / np.linalg.norm(z) if np.linalg.norm(z) > 1e-6 else M[0, 2]
    x = M[0, 0] - (M[0, 0] @ z) * z
    if np.linalg.norm(x) < 1e-6:
        x = M[0, 1] - (M[0, 1] @ z) * z
    x = x / np.linalg.norm(x)
    y = np.array([z[1] * x[2] - z[2] * x[1], z[2] * x[0] - z[0] * x[2], z[0] * x[1] - z[1] * x[0]])
    return np.stack([x, y, z]), o.mean(axis=0)


def _exact_test(points, M, o, lo, hi, padv, ci, pi) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The candidate pairs ``(ci, pi)`` inside their box: the boxes' thinnest axis first, then the two
    others on the survivors; coordinates computed as :func:`motion_coordinates` does, bit for bit."""
    first, *rest = np.argsort((hi - lo).mean(axis=0), kind="stable")
    d = np.take(points, pi, axis=0) - np.take(o, ci, axis=0)
    p = np.take(padv, pi)

    def axis(k, d, ci, p):
        Mk = np.take(np.ascontiguousarray(M[:, k]), ci, axis=0)
        yk = d[:, 0] * Mk[:, 0] + d[:, 1] * Mk[:, 1] + d[:, 2] * Mk[:, 2]
        lok, hik = np.ascontiguousarray(lo[:, k]), np.ascontiguousarray(hi[:, k])
        return yk, (yk >= np.take(lok, ci) - p) & (yk <= np.take(hik, ci) + p)

    y0, ok = axis(first, d, ci, p)
    ci, pi, d, p, y0 = ci[ok], pi[ok], d[ok], p[ok], y0[ok]
    (y1, ok1), (y2, ok2) = (axis(k, d, ci, p) for k in rest)
    ok = ok1 & ok2
    Y = np.empty((int(ok.sum()), 3))
    Y[:, first], Y[:, rest[0]], Y[:, rest[1]] = y0[ok], y1[ok], y2[ok]
    return ci[ok], pi[ok], Y
