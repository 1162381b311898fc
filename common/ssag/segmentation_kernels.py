"""Numba kernels of the room segmentation (:mod:`common.ssag.segmentation`).

Grids are C-contiguous ``(H, W)`` arrays; a cell index is ``row * W + col``; neighbourhoods are
4-connected everywhere (the paper's CC_4, §3.2.1). Every kernel is O(H·W) (up to the inverse
Ackermann factor of union-find) and allocation-bounded by the grid size.
"""

from __future__ import annotations

import numpy as np
from numba import njit

_DR = np.array([-1, 1, 0, 0], dtype=np.int64)
_DC = np.array([0, 0, -1, 1], dtype=np.int64)


@njit(cache=True)
def max_value(grid: np.ndarray) -> int:
    """The largest value of an integer grid, at least 0 (one pass, no temporary)."""
    h, w = grid.shape
    top = 0
    for r in range(h):
        for c in range(w):
            if grid[r, c] > top:
                top = grid[r, c]
    return top


@njit(cache=True)
def bfs_fill(labels: np.ndarray, domain: np.ndarray) -> None:
    """Multi-source geodesic wavefront, in place: every unlabelled (0) cell of ``domain`` that
    is 4-connected through ``domain`` to a labelled cell takes the label of the labelled cell
    nearest to it in 4-connected path length; a cell equidistant from several labels takes the
    smallest of them. Labelled cells act as sources wherever they are (in ``domain`` or not).
    """
    h, w = labels.shape
    state = np.zeros((h, w), dtype=np.uint8)  # 1: reached in the current layer, 2: final
    cur = np.empty(h * w, dtype=np.int32)
    nc = 0
    # layer 1: unlabelled domain cells next to a labelled cell (smallest neighbouring label)
    for r in range(h):
        for c in range(w):
            if labels[r, c] != 0 or not domain[r, c]:
                continue
            best = 0
            if r > 0 and labels[r - 1, c] > 0:
                best = labels[r - 1, c]
            if r < h - 1 and labels[r + 1, c] > 0 and (best == 0 or labels[r + 1, c] < best):
                best = labels[r + 1, c]
            if c > 0 and labels[r, c - 1] > 0 and (best == 0 or labels[r, c - 1] < best):
                best = labels[r, c - 1]
            if c < w - 1 and labels[r, c + 1] > 0 and (best == 0 or labels[r, c + 1] < best):
                best = labels[r, c + 1]
            if best > 0:
                state[r, c] = 1
                cur[nc] = r * w + c
                nc += 1
    # write layer 1 only now, so that its cells do not act as sources for each other
    for i in range(nc):
        r, c = cur[i] // w, cur[i] % w
        best = 0
        for k in range(4):
            rr, cc = r + _DR[k], c + _DC[k]
            if 0 <= rr < h and 0 <= cc < w and state[rr, cc] == 0:
                lab = labels[rr, cc]
                if lab > 0 and (best == 0 or lab < best):
                    best = lab
        labels[r, c] = best
    for i in range(nc):
        state[cur[i] // w, cur[i] % w] = 2
    nxt = np.empty(h * w, dtype=np.int32)
    while nc > 0:
        nn = 0
        for i in range(nc):
            r, c = cur[i] // w, cur[i] % w
            lab = labels[r, c]
            for k in range(4):
                rr, cc = r + _DR[k], c + _DC[k]
                if rr < 0 or rr >= h or cc < 0 or cc >= w or not domain[rr, cc]:
                    continue
                s = state[rr, cc]
                if s == 0 and labels[rr, cc] == 0:
                    labels[rr, cc] = lab
                    state[rr, cc] = 1
                    nxt[nn] = rr * w + cc
                    nn += 1
                elif s == 1 and lab < labels[rr, cc]:
                    labels[rr, cc] = lab
        for i in range(nn):
            state[nxt[i] // w, nxt[i] % w] = 2
        cur, nxt = nxt, cur
        nc = nn


@njit(cache=True)
def priority_flood(labels: np.ndarray, level: np.ndarray) -> None:
    """Marker-controlled watershed of the distance map, in place.

    Unlabelled cells with ``level >= 0`` are flooded from the labelled cells in decreasing
    order of level (a hierarchical FIFO queue, Meyer's flooding): a cell takes the label of the
    neighbour that reaches it first, and is queued at ``min(its level, the current level)``.
    Flooding from high to low distance makes the boundary between two seeds fall on the
    narrowest cross-section between them (the saddle of the distance map, i.e. the doorway).
    Ties go to the label queued first (raster order of the seeds, then FIFO).
    """
    h, w = labels.shape
    top = max_value(level)
    head = np.full(top + 1, -1, dtype=np.int64)
    tail = np.full(top + 1, -1, dtype=np.int64)
    nxt = np.empty(h * w, dtype=np.int32)  # FIFO links; set on every push
    for r in range(h):
        for c in range(w):
            if labels[r, c] > 0 and level[r, c] >= 0:
                p = r * w + c
                k = level[r, c]
                nxt[p] = -1
                if tail[k] == -1:
                    head[k] = p
                else:
                    nxt[tail[k]] = p
                tail[k] = p
    k = top
    while k >= 0:
        p = head[k]
        if p == -1:
            k -= 1
            continue
        head[k] = nxt[p]
        if head[k] == -1:
            tail[k] = -1
        r, c = p // w, p % w
        lab = labels[r, c]
        for d in range(4):
            rr, cc = r + _DR[d], c + _DC[d]
            if rr < 0 or rr >= h or cc < 0 or cc >= w:
                continue
            if labels[rr, cc] != 0 or level[rr, cc] < 0:
                continue
            labels[rr, cc] = lab
            q = rr * w + cc
            kq = min(level[rr, cc], k)
            nxt[q] = -1
            if tail[kq] == -1:
                head[kq] = q
            else:
                nxt[tail[kq]] = q
            tail[kq] = q


@njit(cache=True)
def _find(parent: np.ndarray, p: int) -> int:
    while parent[p] != p:  # path halving
        parent[p] = parent[parent[p]]
        p = parent[p]
    return p


@njit(cache=True)
def _sorted_cells(level: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    """Flat indices of the cells with level >= 0 in decreasing level (counting sort), the start
    offset of every level in that order, and the top level (-1 if there is no such cell)."""
    h, w = level.shape
    flat = level.ravel()
    top = -1
    for i in range(flat.size):
        if flat[i] > top:
            top = flat[i]
    count = np.zeros(top + 2, dtype=np.int64)
    for i in range(flat.size):
        if flat[i] >= 0:
            count[flat[i]] += 1
    start = np.zeros(top + 2, dtype=np.int64)
    for k in range(top - 1, -1, -1):
        start[k] = start[k + 1] + count[k + 1]
    fill = start.copy()
    order = np.empty(max(start[0] + count[0], 1), dtype=np.int64)
    for i in range(flat.size):
        k = flat[i]
        if k >= 0:
            order[fill[k]] = i
            fill[k] += 1
    return order, start, top


@njit(cache=True)
def component_tree(level: np.ndarray):
    """The component tree (max-tree) of the level map: nodes are the 4-connected components of
    ``{level >= k}`` for every k at which the component changed.

    Built bottom-up by union-find, adding cells in decreasing level. Node ids are a topological
    order (every child id < its parent id). Returns ``(node_level, node_area, node_parent,
    node_rep, node_peak)`` of length n_nodes: the level k of the node, its cell count, its
    parent node (-1 for a root, i.e. a component of ``{level >= 0}``), one of its cells (flat
    index), and the highest level inside it.
    """
    h, w = level.shape
    n = h * w
    order, start, top = _sorted_cells(level)
    n_cells = order.size if top >= 0 else 0
    # parent: union-find links (-1: cell not added yet). The per-root bookkeeping is one record
    # per cell, so that a union touches one cache line per root (cells are visited in level
    # order, i.e. scattered in memory): rec[x] = (size, stamp, made, cur_node) with stamp = the
    # level at which root x was last touched, made = the level at which it got its newest node,
    # cur_node = that node. Records are written when the cell is added.
    parent = np.full(n, -1, dtype=np.int32)
    rec = np.empty((n, 4), dtype=np.int32)
    m = max(n_cells, 1)
    node_level = np.empty(m, dtype=np.int64)
    node_area = np.empty(m, dtype=np.int64)
    node_parent = np.empty(m, dtype=np.int64)
    node_rep = np.empty(m, dtype=np.int64)
    node_peak = np.empty(m, dtype=np.int64)
    touched_root = np.empty(m, dtype=np.int64)
    touched_node = np.empty(m, dtype=np.int64)
    n_nodes = 0
    for k in range(top, -1, -1):
        nt = 0
        end = start[k - 1] if k > 0 else n_cells
        for i in range(start[k], end):
            p = order[i]
            parent[p] = p
            rec[p, 0] = 1
            rec[p, 1] = k
            rec[p, 2] = -1
            rec[p, 3] = -1
            touched_root[nt] = p
            touched_node[nt] = -1
            nt += 1
            r = p // w
            c = p - r * w
            a = p  # root of p's component
            for d in range(4):
                if d == 0:
                    if r == 0:
                        continue
                    q = p - w
                elif d == 1:
                    if r == h - 1:
                        continue
                    q = p + w
                elif d == 2:
                    if c == 0:
                        continue
                    q = p - 1
                else:
                    if c == w - 1:
                        continue
                    q = p + 1
                if parent[q] == -1:
                    continue
                b = _find(parent, q)
                if a == b:
                    continue
                if rec[b, 1] != k:  # first change of an older component at this level
                    rec[b, 1] = k
                    touched_root[nt] = b
                    touched_node[nt] = rec[b, 3]
                    nt += 1
                if rec[a, 1] != k:
                    rec[a, 1] = k
                    touched_root[nt] = a
                    touched_node[nt] = rec[a, 3]
                    nt += 1
                if rec[a, 0] < rec[b, 0]:
                    a, b = b, a
                parent[b] = a
                rec[a, 0] += rec[b, 0]
        for i in range(nt):
            root = _find(parent, touched_root[i])
            if rec[root, 2] != k:
                rec[root, 2] = k
                node_level[n_nodes] = k
                node_area[n_nodes] = rec[root, 0]
                node_parent[n_nodes] = -1
                node_rep[n_nodes] = root
                node_peak[n_nodes] = k
                rec[root, 3] = n_nodes
                n_nodes += 1
            child = touched_node[i]
            if child >= 0:
                me = rec[root, 3]
                node_parent[child] = me
                if node_peak[child] > node_peak[me]:
                    node_peak[me] = node_peak[child]
    return (node_level[:n_nodes], node_area[:n_nodes], node_parent[:n_nodes],
            node_rep[:n_nodes], node_peak[:n_nodes])


@njit(cache=True)
def paint_nodes(level: np.ndarray, reps: np.ndarray, levels: np.ndarray,
                labels: np.ndarray) -> None:
    """Label node i (the 4-connected component of ``{level >= levels[i]}`` containing cell
    ``reps[i]``) with i + 1 in ``labels``, in place. Nodes must be disjoint."""
    h, w = level.shape
    stack = np.empty(h * w, dtype=np.int32)
    for i in range(len(reps)):
        k = levels[i]
        lab = i + 1
        stack[0] = reps[i]
        labels[reps[i] // w, reps[i] % w] = lab
        ns = 1
        while ns > 0:
            ns -= 1
            p = stack[ns]
            r, c = p // w, p % w
            for d in range(4):
                rr, cc = r + _DR[d], c + _DC[d]
                if 0 <= rr < h and 0 <= cc < w and level[rr, cc] >= k and labels[rr, cc] == 0:
                    labels[rr, cc] = lab
                    stack[ns] = rr * w + cc
                    ns += 1


@njit(cache=True)
def relabel_in_raster_order(labels: np.ndarray, keep: np.ndarray) -> int:
    """In place: zero cells outside ``keep``, renumber the remaining labels 1..n in raster
    order of their first cell. Returns n."""
    h, w = labels.shape
    top = max_value(labels)
    new = np.zeros(top + 1, dtype=np.int32)
    n = 0
    for r in range(h):
        for c in range(w):
            lab = labels[r, c]
            if lab <= 0 or not keep[r, c]:
                labels[r, c] = 0
                continue
            if new[lab] == 0:
                n += 1
                new[lab] = n
            labels[r, c] = new[lab]
    return n


@njit(cache=True)
def drop_small_labels(labels: np.ndarray, min_cells: int) -> None:
    """In place: labels with fewer than ``min_cells`` cells become 0."""
    h, w = labels.shape
    top = max_value(labels)
    area = np.zeros(top + 1, dtype=np.int64)
    for r in range(h):
        for c in range(w):
            if labels[r, c] > 0:
                area[labels[r, c]] += 1
    small = False
    for i in range(1, top + 1):
        if 0 < area[i] < min_cells:
            small = True
    if not small:
        return
    for r in range(h):
        for c in range(w):
            lab = labels[r, c]
            if lab > 0 and area[lab] < min_cells:
                labels[r, c] = 0


@njit(cache=True)
def label_leftover_components(labels: np.ndarray, domain: np.ndarray, min_cells: int) -> None:
    """In place: each 4-connected component of unlabelled ``domain`` cells with at least
    ``min_cells`` cells gets a new label (above the current maximum); smaller ones stay 0."""
    h, w = labels.shape
    top = max_value(labels)
    seen = np.zeros((h, w), dtype=np.uint8)
    stack = np.empty(h * w, dtype=np.int64)
    comp = np.empty(h * w, dtype=np.int64)
    for r0 in range(h):
        for c0 in range(w):
            if not domain[r0, c0] or labels[r0, c0] != 0 or seen[r0, c0]:
                continue
            seen[r0, c0] = 1
            stack[0] = r0 * w + c0
            ns = 1
            nc = 0
            while ns > 0:
                ns -= 1
                p = stack[ns]
                comp[nc] = p
                nc += 1
                r, c = p // w, p % w
                for d in range(4):
                    rr, cc = r + _DR[d], c + _DC[d]
                    if (0 <= rr < h and 0 <= cc < w and domain[rr, cc] and labels[rr, cc] == 0
                            and not seen[rr, cc]):
                        seen[rr, cc] = 1
                        stack[ns] = rr * w + cc
                        ns += 1
            if nc >= min_cells:
                top += 1
                for i in range(nc):
                    labels[comp[i] // w, comp[i] % w] = top


@njit(cache=True)
def fill_small_holes(free: np.ndarray, candidate: np.ndarray, max_cells: int) -> None:
    """In place on uint8 ``free``: every 8-connected component of non-free cells that has at
    most ``max_cells`` cells, does not touch the grid border and contains a ``candidate`` cell
    becomes free (1). Each component is explored with an early stop after max_cells + 1 cells,
    so the cost is bounded by the candidates, not by the (large) non-free area."""
    h, w = free.shape
    seen = np.zeros((h, w), dtype=np.uint8)
    stack = np.empty(max_cells + 2, dtype=np.int64)
    comp = np.empty(max_cells + 2, dtype=np.int64)
    for r0 in range(h):
        for c0 in range(w):
            if free[r0, c0] or not candidate[r0, c0] or seen[r0, c0]:
                continue
            seen[r0, c0] = 1
            stack[0] = r0 * w + c0
            ns = 1
            nc = 0
            small = True
            while ns > 0:
                ns -= 1
                p = stack[ns]
                r, c = p // w, p % w
                if r == 0 or c == 0 or r == h - 1 or c == w - 1:
                    small = False
                    break
                comp[nc] = p
                nc += 1
                if nc > max_cells:
                    small = False
                    break
                for dr in range(-1, 2):
                    for dc in range(-1, 2):
                        rr, cc = r + dr, c + dc
                        if not free[rr, cc] and not seen[rr, cc]:
                            seen[rr, cc] = 1
                            if ns < max_cells + 1:
                                stack[ns] = rr * w + cc
                                ns += 1
                            else:
                                small = False
                if not small:
                    break
            if small:
                for i in range(nc):
                    free[comp[i] // w, comp[i] % w] = 1
