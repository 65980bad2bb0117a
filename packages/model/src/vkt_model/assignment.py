"""Exact linear assignment for batches of small dense problems: the exact EMD's solver.

For each square cost matrix C (N, N) of a batch, the permutation sigma minimising sum_i C[i, sigma(i)]: the same
optimum as scipy's `linear_sum_assignment`, found pair by pair in compiled code (numba, `nogil`) with the pairs
split over a thread pool. The method is the shortest augmenting path one of Jonker and Volgenant, dense:
1. Warm start: row reduction u_i = min_j C_ij, column prices v_j = min_i (C_ij - u_i); each column goes to the row
   attaining its price if that row has no column yet (about 70% of the rows on the benchmark's chain-like sets).
2. Each row left free, in a fixed pseudo-random order: Dijkstra over the columns on the reduced costs C_ij - v_j
   from that row until it settles a free column (at the start, a free column among equally close ones is taken
   first: duplicate points make such ties), then the settled columns' prices move by their distance and the path
   is flipped. Every step keeps the prices dual feasible (no epsilon, no approximation), so the result is an
   optimal assignment, exact up to floating-point rounding; equal-cost optima may be broken differently.
The inner loops run branch-free over all N columns so that LLVM vectorises them; the least key is found on the
order-preserving int64 image of the float64 bit patterns, whose min reduction vectorises where a float one does not.
For point sets, each pair's costs are computed inside the compiled loop (no (K, N, N) tensor is built).

The compiled functions are cached on disk (`cache=True`): the first call in a fresh environment compiles them
(about 5 s), later processes load them (about 0.5 s).
"""

from __future__ import annotations

import functools
import math
from concurrent.futures import ThreadPoolExecutor
from itertools import pairwise

import numba
import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic

from vkt_data.cpus import usable_cpus

_IMAX = np.int64(0x7FFFFFFFFFFFFFFF)
_INF = np.inf
_BIG = 2.0**900
_jit = functools.partial(numba.njit, nogil=True, cache=True)


@intrinsic
def _bits(typingctx, value):
    """The int64 with the bit pattern of a float64 (a register move)."""

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.IntType(64))

    return types.int64(types.float64), codegen


@intrinsic
def _float(typingctx, value):
    """The float64 with the bit pattern of an int64."""

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.DoubleType())

    return types.float64(types.int64), codegen


@_jit(inline="always")
def _order(value):
    """An int64 that orders as the float64 value does (NaN aside; -0.0 just below 0.0): its integer min vectorises
    where a float min reduction does not."""
    b = _bits(value)
    return b ^ ((b >> 63) & _IMAX)


@_jit(inline="always")
def _first(values, least, maybe=False):
    """The first j with _order(values[j]) == least, compared as bit patterns four at a time; it must occur, unless
    `maybe`, and then len(values) - 1 stands for none (or the last)."""
    bits = values.view(np.int64)
    b = least ^ ((least >> 63) & _IMAX)  # _order is its own inverse
    n = bits.shape[0]
    j = 0
    while j + 4 <= n:
        if (bits[j] == b) | (bits[j + 1] == b) | (bits[j + 2] == b) | (bits[j + 3] == b):
            break
        j += 4
    while bits[j] != b and (not maybe or j + 1 < n):
        j += 1
    return j


@_jit(inline="always")
def _lower_prices(ci, i, ui, v, owner):
    """v_j = min(v_j, c_ij - u_i), the column reduction of the row-reduced costs one row at a time, with owner_j the
    first row that attains it."""
    for j in range(ci.shape[0]):
        h = ci[j] - ui
        if h < v[j]:
            v[j] = h
            owner[j] = i


@_jit
def _solve(c, v, owner, x, y, vv, key, dist, done, pred, free):
    """Min-cost perfect matching of the square cost matrix c (n, n) into x (row -> column), from the warm start's
    column prices v_j = min_i (c_ij - min_j' c_ij') and owner_j, a row attaining that minimum; the rest is scratch."""
    n = c.shape[0]
    # each column goes to the row attaining its price if that row has none yet: for that row, every column's
    # reduced cost c_ij - v_j is at least min_j c_ij, which this one attains, so the prices stay dual feasible
    for i in range(n):
        x[i] = -1
    for j in range(n):
        i = owner[j]
        if x[i] < 0:
            x[i] = j
            y[j] = i
        else:
            y[j] = -1
    nfree = 0
    for i in range(n):
        if x[i] < 0:
            free[nfree] = i
            nfree += 1
    # the free rows in a fixed pseudo-random order: rows in chain order augment along longer paths
    state = np.uint64(0x9E3779B97F4A7C15)
    for t in range(nfree - 1, 0, -1):
        state ^= state << np.uint64(13)
        state ^= state >> np.uint64(7)
        state ^= state << np.uint64(17)
        r = np.int64(state % np.uint64(t + 1))
        free[t], free[r] = free[r], free[t]
    # shortest augmenting paths (Dijkstra on the reduced costs); vv is v with -inf at the columns settled so far,
    # so that they never relax again
    for j in range(n):
        vv[j] = v[j]
    for t in range(nfree):
        f = free[t]
        cf = c[f]
        ff = float(f)
        least = _IMAX
        for j in range(n):
            h = cf[j] - v[j]
            key[j] = h
            pred[j] = ff
            o = _order(h)
            least = o if o < least else least
        j1 = _first(key, least)
        if y[j1] >= 0 and j1 + 1 < n:  # a free column as close, if any (duplicate points make many such ties)
            j = j1 + 1 + _first(key[j1 + 1 :], least, True)  # the next one as close (or the last column)
            while j < n and (_order(key[j]) != least or y[j] >= 0):
                j += 1
            j1 = j if j < n else j1
        settled = 0
        while True:
            low = key[j1]
            dist[settled] = low
            done[settled] = j1
            settled += 1
            key[j1] = _INF
            vv[j1] = -_INF
            if y[j1] < 0:
                break
            i = y[j1]
            ci = c[i]
            offset = ci[j1] - v[j1] - low
            fi = float(i)
            least = _IMAX
            for j in range(n):
                h = ci[j] - vv[j] - offset
                kj = key[j]
                if h < kj:
                    kj = h
                    key[j] = h
                    pred[j] = fi
                o = _order(kj)
                least = o if o < least else least
            j1 = _first(key, least)
        for s in range(settled):
            j = done[s]
            v[j] += dist[s] - low
            vv[j] = v[j]
        j = j1
        while True:  # flip the path back to f
            i = int(pred[j])
            y[j] = i
            x[i], j = j, x[i]
            if i == f:
                break


@_jit(inline="always")
def _shrink(c, v, big):
    """Scale the costs and prices by a power of two (exactly) when the largest |cost| exceeds 2^900, so that no
    difference or sum of prices overflows; the optimum is unchanged."""
    if big > _BIG:
        factor = math.ldexp(1.0, 900 - math.frexp(big)[1])
        n = c.shape[0]
        for i in range(n):
            for j in range(n):
                c[i, j] *= factor
        for j in range(n):
            v[j] *= factor


@_jit
def _scratch(n):
    return (
        np.empty(n, np.int64),  # x
        np.empty(n, np.int64),  # y
        np.empty(n),  # v
        np.empty(n),  # vv
        np.empty(n),  # key
        np.empty(n),  # dist
        np.empty(n, np.int64),  # done
        np.empty(n),  # pred
        np.empty(n, np.int64),  # free
        np.empty(n, np.int64),  # owner
    )


@_jit
def _assign_costs(cost, out):
    """cost (K, n, n) float64 -> out (K, n): each pair's optimal column per row; identity for non-finite pairs."""
    K, n, _ = cost.shape
    x, y, v, vv, key, dist, done, pred, free, owner = _scratch(n)
    c = np.empty((n, n))
    for k in range(K):
        finite = True
        big = 0.0
        for j in range(n):
            v[j] = _INF
        for i in range(n):
            ci = c[i]
            least = _IMAX
            top = -_IMAX
            for j in range(n):
                h = cost[k, i, j]
                ci[j] = h
                o = _order(h)
                least = o if o < least else least
                top = o if o > top else top
            finite &= least >= -0x7FF0000000000000 and top < 0x7FF0000000000000  # in (-inf, inf), not NaN
            big = max(big, abs(_float(least ^ ((least >> 63) & _IMAX))), abs(_float(top ^ ((top >> 63) & _IMAX))))
            _lower_prices(ci, i, ci[_first(ci, least)], v, owner)
        if finite:
            _shrink(c, v, big)
            _solve(c, v, owner, x, y, vv, key, dist, done, pred, free)
            out[k] = x
        else:
            for i in range(n):
                out[k, i] = i


@_jit
def _assign_points(pred_points, target_points, p, out):
    """Points (K, n, d), (K, n, d) float64 -> out (K, n) for the cost ||a_i - b_j||^p; identity if non-finite."""
    K, n, dims = pred_points.shape
    x, y, v, vv, key, dist, done, pred, free, owner = _scratch(n)
    c = np.empty((n, n))
    columns = np.empty((dims, n))
    for k in range(K):
        finite = True
        top = np.int64(0)  # the bits of the largest squared distance (>= 0: bits order as the values do)
        top_cost = np.int64(0)  # and of the largest cost for p > 2
        for j in range(n):
            v[j] = _INF
            for e in range(dims):
                columns[e, j] = target_points[k, j, e]
                finite &= np.isfinite(target_points[k, j, e]) and np.isfinite(pred_points[k, j, e])
        for i in range(n):
            ci = c[i]
            for e in range(dims - 1):
                a = pred_points[k, i, e]
                ce = columns[e]
                if e == 0:
                    for j in range(n):
                        diff = a - ce[j]
                        ci[j] = diff * diff
                else:
                    for j in range(n):
                        diff = a - ce[j]
                        ci[j] += diff * diff
            # the last coordinate, with the least and largest squared distance
            a = pred_points[k, i, dims - 1]
            ce = columns[dims - 1]
            low = _IMAX
            if p == 1:
                for j in range(n):
                    diff = a - ce[j]
                    s = diff * diff + (ci[j] if dims > 1 else 0.0)
                    b = _bits(s)
                    low = b if b < low else low
                    top = b if b > top else top
                    ci[j] = np.sqrt(s)
            else:
                for j in range(n):
                    diff = a - ce[j]
                    s = diff * diff + (ci[j] if dims > 1 else 0.0)
                    b = _bits(s)
                    low = b if b < low else low
                    top = b if b > top else top
                    ci[j] = s
            ui = np.sqrt(_float(low)) if p == 1 else _float(low)  # the least cost: sqrt is monotone
            if p != 1 and p != 2:
                least = _IMAX
                for j in range(n):
                    ci[j] = np.sqrt(ci[j]) ** p
                    b = _bits(ci[j])
                    least = b if b < least else least
                    top_cost = b if b > top_cost else top_cost
                ui = _float(least)
            _lower_prices(ci, i, ui, v, owner)
        finite &= top < 0x7FF0000000000000 and top_cost < 0x7FF0000000000000  # no overflow to inf
        if finite:
            _shrink(c, v, np.sqrt(_float(top)) if p == 1 else _float(top if p == 2 else top_cost))
            _solve(c, v, owner, x, y, vv, key, dist, done, pred, free)
            out[k] = x
        else:
            for i in range(n):
                out[k, i] = i


@functools.lru_cache(maxsize=8)
def _thread_pool(threads: int) -> ThreadPoolExecutor:
    return ThreadPoolExecutor(max_workers=threads, thread_name_prefix="vkt-assignment")


def _batched(kernel, arrays: tuple[np.ndarray, ...], extra: tuple, pairs: int, n: int, threads: int) -> np.ndarray:
    """Run kernel(*chunks, *extra, out_chunk) over the pairs, in chunks spread over the thread pool."""
    out = np.empty((pairs, n), np.int64)
    if pairs == 0 or n == 0:
        return out
    threads = threads or usable_cpus()
    chunks = min(pairs, 4 * threads) if threads > 1 and pairs * n * n >= 200_000 else 1
    if chunks == 1:
        kernel(*arrays, *extra, out)
        return out
    bounds = np.linspace(0, pairs, chunks + 1).astype(int)
    pool = _thread_pool(threads)
    jobs = [pool.submit(kernel, *(a[lo:hi] for a in arrays), *extra, out[lo:hi]) for lo, hi in pairwise(bounds)]
    for job in jobs:
        job.result()
    return out


def assign_costs(cost: np.ndarray, threads: int = 0) -> np.ndarray:
    """cost (K, N, N) -> for each pair, the column matched to each row (K, N) int64; identity for non-finite pairs."""
    cost = np.ascontiguousarray(cost, dtype=np.float64)
    if cost.ndim != 3 or cost.shape[1] != cost.shape[2]:
        raise ValueError(f"assignment: costs must be (K, N, N), got {cost.shape}")
    return _batched(_assign_costs, (cost,), (), cost.shape[0], cost.shape[1], threads)


def assign_points(pred: np.ndarray, target: np.ndarray, p: int = 1, threads: int = 0) -> np.ndarray:
    """Equal-size point sets (K, N, D), (K, N, D) -> the optimal assignment (K, N) for the cost ||a_i - b_j||^p.

    The costs are computed inside the compiled code, a pair at a time (the (K, N, N) tensor is never built); a pair
    with a non-finite coordinate or distance gets the identity.
    """
    pred = np.ascontiguousarray(pred, dtype=np.float64)
    target = np.ascontiguousarray(target, dtype=np.float64)
    if pred.ndim != 3 or pred.shape != target.shape:
        raise ValueError(f"assignment: point sets must both be (K, N, D), got {pred.shape} and {target.shape}")
    if p != int(p) or p < 1:
        raise ValueError(f"assignment: the exponent p must be an integer >= 1, got {p}")
    if pred.shape[2] == 0:  # no coordinates: every cost is 0
        return np.broadcast_to(np.arange(pred.shape[1]), pred.shape[:2]).copy()
    return _batched(_assign_points, (pred, target), (int(p),), pred.shape[0], pred.shape[1], threads)
