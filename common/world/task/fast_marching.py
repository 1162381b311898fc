"""Second-order Fast Marching from source cells, in numba: scikit-fmm's algorithm, outside only.

:func:`march_from_sources` computes what ``skfmm.distance(phi, dx=1, order=2, narrow=n)``
returns OUTSIDE the sources for ``phi = −1`` on the source cells, ``+1`` on the other cells of
the domain and masked elsewhere, bit for bit (tested against scikit-fmm on random grids): the
same frozen initialisation (the zero level half-way between a source and its neighbour), the
same second-order upwind update with its first-order fallbacks, the same heap keys, the same
batches of equal keys frozen together, the same narrow-band stop, and the same floating-point
operations in the same order. It is for the planner, which marches a fresh field almost every
step: scikit-fmm also marches the inside of the sources, allocates per call and checks bounds
at every neighbour; this kernel skips the inside, pads the grid with two masked cells instead of
bounds checks and reuses its scratch, and is about 1.7× faster (480² open grid: 44 vs 77 ms).

Why only the outside is enough: a non-source cell that touches a source is frozen at the start
(it borders the zero level), so every cell the march updates has only non-source 4-neighbours,
and the second-order stencil's far neighbour, when it is a source, is a source bordering the
zero level, frozen at the start too. The inside march never changes an outside value.

Sethian, *Level Set Methods and Fast Marching Methods* (1999), ch. 8; scikit-fmm
(``base_marcher.cpp``, ``distance_marcher.cpp``).
"""

from __future__ import annotations

import math
import threading

import numpy as np
from numba import njit

FAR = np.int8(0)
NARROW = np.int8(1)
FROZEN = np.int8(2)
MASK = np.int8(3)

_AA = 9.0 / 4.0
_ONE_THIRD = 1.0 / 3.0
_MAX = np.finfo(np.float64).max


@njit(cache=True, inline="always")
def _sift_up(keys, addrs, pos, k):
    key = keys[k]
    a = addrs[k]
    while k > 0:
        parent = (k - 1) >> 1
        if keys[parent] <= key:
            break
        keys[k] = keys[parent]
        addrs[k] = addrs[parent]
        pos[addrs[k]] = k
        k = parent
    keys[k] = key
    addrs[k] = a
    pos[a] = k


@njit(cache=True, inline="always")
def _sift_down(keys, addrs, pos, k, n):
    key = keys[k]
    a = addrs[k]
    while True:
        child = 2 * k + 1
        if child >= n:
            break
        if child + 1 < n and keys[child + 1] < keys[child]:
            child += 1
        if keys[child] >= key:
            break
        keys[k] = keys[child]
        addrs[k] = addrs[child]
        pos[addrs[k]] = k
        k = child
    keys[k] = key
    addrs[k] = a
    pos[a] = k


@njit(cache=True, inline="always")
def _update_order_one(flag, dist, i, stride):
    a = 0.0
    b = 0.0
    c = 0.0
    for dim in range(2):
        off = stride if dim == 0 else 1
        value = _MAX
        for n in (i - off, i + off):
            if flag[n] == FROZEN and abs(dist[n]) < abs(value):
                value = dist[n]
        if value < _MAX:
            a += 1.0
            b -= 2.0 * value
            c += value * value
    c -= 1.0
    det = b * b - 4.0 * a * c
    if det >= 0.0:
        return (-b + math.sqrt(det)) / 2.0 / a
    return -b / (2.0 * a)


@njit(cache=True, inline="always")
def _update_order_two(flag, dist, i, stride):
    """scikit-fmm's ``updatePointOrderTwo`` for a cell outside the sources (phi > 0)."""
    a = 0.0
    b = 0.0
    c = 0.0
    for dim in range(2):
        off = stride if dim == 0 else 1
        value1 = _MAX
        value2 = _MAX
        for step in (-off, off):
            n = i + step
            if flag[n] == FROZEN and abs(dist[n]) < abs(value1):
                value1 = dist[n]
                n2 = n + step
                if flag[n2] == FROZEN and ((dist[n2] <= value1 and value1 >= 0.0)
                                           or (dist[n2] >= value1 and value1 <= 0.0)):
                    value2 = dist[n2]
        if value2 < _MAX:
            tp = _ONE_THIRD * (4.0 * value1 - value2)
            a += _AA
            b -= 2.0 * _AA * tp
            c += _AA * (tp * tp)
        elif value1 < _MAX:
            a += 1.0
            b -= 2.0 * value1
            c += value1 * value1
    c -= 1.0
    det = b * b - 4.0 * a * c
    if det >= 0.0:
        return (-b + math.sqrt(det)) / 2.0 / a
    return _update_order_one(flag, dist, i, stride)


@njit(cache=True, inline="always")
def _reset_key(keys, addrs, pos, size, n, d):
    k = pos[n]
    old = keys[k]
    keys[k] = abs(d)
    if abs(d) < old:
        _sift_up(keys, addrs, pos, k)
    else:
        _sift_down(keys, addrs, pos, k, size)


@njit(cache=True)
def _march(domain, sources, narrow, out, flag, src, border, dist, keys, addrs, pos, batch):
    """The march on a grid padded by two masked cells all round (so that every neighbour and
    second neighbour exists: off the grid reads as masked, as in scikit-fmm's ``_getN``).
    ``flag`` … ``batch``: scratch of at least the padded grid's size (:class:`_Scratch`)."""
    h, w = domain.shape
    stride = w + 4
    total = (h + 4) * stride
    flag[:total] = MASK
    src[:total] = False
    border[:total] = False
    for r in range(h):
        base = (r + 2) * stride + 2
        for c in range(w):
            if domain[r, c]:
                flag[base + c] = FAR
                src[base + c] = sources[r, c]
    # initalizeFrozen: cells whose 4-neighbour lies across the zero level; the half-way
    # distance 1·phi/(phi − phi_n) = 0.5 along each such axis, combined as 1/sqrt(Σ 1/d²).
    # The inside of the sources (sources with no non-source 4-neighbour) is masked.
    for r in range(h):
        for i in range((r + 2) * stride + 2, (r + 2) * stride + 2 + w):
            if flag[i] != FAR:
                continue
            dsum = 0.0
            for off in (stride, 1):
                if (flag[i - off] != MASK and src[i - off] != src[i]) or (
                        flag[i + off] != MASK and src[i + off] != src[i]):
                    dsum += 1.0 / 0.5 / 0.5
            if dsum > 0.0:
                border[i] = True
                dist[i] = -math.sqrt(1.0 / dsum) if src[i] else math.sqrt(1.0 / dsum)
    for r in range(h):
        for i in range((r + 2) * stride + 2, (r + 2) * stride + 2 + w):
            if border[i]:
                flag[i] = FROZEN
            elif src[i] and flag[i] == FAR:
                flag[i] = MASK
    # initalizeNarrow
    size = 0
    for r in range(h):
        for i in range((r + 2) * stride + 2, (r + 2) * stride + 2 + w):
            if flag[i] == FAR and (flag[i - stride] == FROZEN or flag[i + stride] == FROZEN
                                   or flag[i - 1] == FROZEN or flag[i + 1] == FROZEN):
                flag[i] = NARROW
                d = _update_order_two(flag, dist, i, stride)
                dist[i] = d
                keys[size] = abs(d)
                addrs[size] = i
                _sift_up(keys, addrs, pos, size)
                size += 1
    # solve: freeze the smallest key with every equal one, then update their neighbours
    while size > 0:
        value = keys[0]
        if narrow != 0.0 and abs(value) > narrow:
            break
        nb = 0
        while size > 0 and keys[0] == value:
            a = addrs[0]
            size -= 1
            if size > 0:
                keys[0] = keys[size]
                addrs[0] = addrs[size]
                pos[addrs[0]] = 0
                _sift_down(keys, addrs, pos, 0, size)
            flag[a] = FROZEN
            batch[nb] = a
            nb += 1
        for k in range(nb):
            a = batch[k]
            for step in (-stride, stride, -1, 1):
                n = a + step
                f = flag[n]
                if f == NARROW:
                    d = _update_order_two(flag, dist, n, stride)
                    if d != 0.0:
                        dist[n] = d
                        _reset_key(keys, addrs, pos, size, n, d)
                elif f == FAR:
                    d = _update_order_two(flag, dist, n, stride)
                    if d != 0.0:
                        dist[n] = d
                        flag[n] = NARROW
                        keys[size] = abs(d)
                        addrs[size] = n
                        _sift_up(keys, addrs, pos, size)
                        size += 1
                # the second-order stencil's far point, "jumping" over a frozen neighbour
                if flag[n] == FROZEN:
                    n2 = n + step
                    if flag[n2] == NARROW:
                        d = _update_order_two(flag, dist, n2, stride)
                        if d != 0.0:
                            dist[n2] = d
                            _reset_key(keys, addrs, pos, size, n2, d)
    for r in range(h):
        base = (r + 2) * stride + 2
        for c in range(w):
            i = base + c
            out[r, c] = dist[i] if flag[i] == FROZEN and not src[i] else np.inf


#: padded cells up to which a thread keeps its scratch between calls (≈ 35 bytes per cell:
#: ≈ 21 MB); a larger grid (a whole big scene's goal field, computed once and cached) gets
#: arrays of its own that are freed after the call
KEEP_CELLS = 600_000


def _arrays(n: int) -> tuple[np.ndarray, ...]:
    return (np.empty(n, np.int8), np.empty(n, np.bool_), np.empty(n, np.bool_),
            np.empty(n, np.float64), np.empty(n, np.float64),
            np.empty(n, np.int64), np.empty(n, np.int64), np.empty(n, np.int64))


class _Scratch(threading.local):
    """Per-thread work arrays of the march, grown on demand and reused: a fresh set per call
    (8 MB for the planner's 480² window) costs page faults and evicts the caller's data from
    the caches, more than the march saves."""

    def __init__(self) -> None:
        self.size = 0
        self.arrays: tuple[np.ndarray, ...] = ()

    def take(self, total: int) -> tuple[np.ndarray, ...]:
        if total > KEEP_CELLS:
            return _arrays(total)
        if total > self.size:
            self.size = min(max(total, 2 * self.size), KEEP_CELLS)
            self.arrays = _arrays(self.size)
        return self.arrays


_SCRATCH = _Scratch()


def march_from_sources(domain: np.ndarray, sources: np.ndarray,
                       narrow: float = 0.0) -> np.ndarray:
    """Raw second-order FMM distance (cells, float64) from the zero level half-way between the
    ``sources`` and the other ``domain`` cells, for the domain's non-source cells; ``inf`` on
    the sources, outside the domain and where the march did not reach (``narrow`` > 0 stops it
    at that raw distance, as scikit-fmm's narrow band). ``domain`` and ``sources`` are 2-D bool
    arrays of one shape, the sources inside the domain."""
    dom = np.ascontiguousarray(domain, dtype=np.bool_)
    src = np.ascontiguousarray(sources, dtype=np.bool_)
    if dom.ndim != 2 or dom.shape != src.shape:
        raise ValueError(f"domain {dom.shape} and sources {src.shape} must be one 2-D shape")
    out = np.empty(dom.shape, dtype=np.float64)
    if dom.size:
        total = (dom.shape[0] + 4) * (dom.shape[1] + 4)
        _march(dom, src & dom, float(narrow), out, *_SCRATCH.take(total))
    return out
