"""Compiled inner loops of the surface-distance metrics (numba): ADD, ADI, MSSD and MSPD per symmetry.

``error_model="numpy"``: no Python ZeroDivisionError check per division, which would keep
the loops from being vectorised (a zero depth gives inf, as in numpy).

Each visits every model vertex once per pose (and symmetry); written as plain loops they run
at the speed of the arithmetic, where the same in numpy needs several (N, 3) temporaries per
call. Pure functions of arrays; the callers in :mod:`metrics_node.pose_error` own the maths
and check the inputs, except that the one-pose kernels (``add_one``, ``mssd_one``,
``mspd_one``) check the shapes and values of the poses and K themselves, see below.
Compiled on first use and cached on disk (``NUMBA_CACHE_DIR``, inside the checkout).
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit, types


# IEEE arithmetic except that sums may be reordered (vectorised) and a*b+c fused; the inputs
# are checked finite by the callers. No approximate functions: sqrt stays correctly rounded.
_FAST = {"reassoc", "contract", "nnan", "ninf", "nsz"}


@njit(cache=True, nogil=True, fastmath=_FAST, error_model="numpy")
def add_sum(xT: np.ndarray, R_e: np.ndarray, t_e: np.ndarray, R_g: np.ndarray,
            t_g: np.ndarray) -> float:
    """``sum_i |D x_i + d|`` over the columns of ``xT`` (3, N), with ``D = R_e - R_g`` and
    ``d = t_e - t_g``: N times ADD, the difference of the two posed points computed directly,
    so no camera-distance round-off enters it."""
    x0, x1, x2 = xT[0], xT[1], xT[2]
    # D and d as locals (no temporary arrays: an allocation is ~1 % of a small model's ADD).
    d00, d01, d02 = R_e[0, 0] - R_g[0, 0], R_e[0, 1] - R_g[0, 1], R_e[0, 2] - R_g[0, 2]
    d10, d11, d12 = R_e[1, 0] - R_g[1, 0], R_e[1, 1] - R_g[1, 1], R_e[1, 2] - R_g[1, 2]
    d20, d21, d22 = R_e[2, 0] - R_g[2, 0], R_e[2, 1] - R_g[2, 1], R_e[2, 2] - R_g[2, 2]
    e0, e1, e2 = t_e[0] - t_g[0], t_e[1] - t_g[1], t_e[2] - t_g[2]
    total = 0.0
    for i in range(xT.shape[1]):
        a = d00 * x0[i] + d01 * x1[i] + d02 * x2[i] + e0
        b = d10 * x0[i] + d11 * x1[i] + d12 * x2[i] + e1
        c = d20 * x0[i] + d21 * x1[i] + d22 * x2[i] + e2
        total += math.sqrt(a * a + b * b + c * c)
    return total


# --------------------------------------------------------------------------- worst vertex
# max_i of a per-vertex error in the loop that computes it (a second pass over the errors cost
# ~20 % of MSPD): the loop stores each error and reads it back as its bit pattern, whose max
# it takes. Non-negative doubles order like their bit patterns, and an integer max vectorises
# where a float max with its NaN rules does not; without the sign bit, NaN of either sign
# (x86's 0/0 is negative) is above inf, above every number.
#
# worst_projected indexes the vertices unsigned: numba wraps a signed index around if
# negative, and the loop would gather instead of load. The per-vertex error and the per-box
# bound are inline helpers (``inline="always"``: merged at numba's IR level; a helper called
# per block would cost reference counting on every call), and LLVM keeping the 24 matrix
# entries in registers is fragile. After a change check ``inspect_asm()`` (with an empty
# NUMBA_CACHE_DIR: cached code cannot be inspected): ymm vfmadd231pd and vdivpd in the loops,
# no gathers.

PROJECTED_BLOCK = 64  # vertices per block of worst_projected (its boxes: ModelPoints.projection)
_MAGNITUDE = 0x7FFF_FFFF_FFFF_FFFF  # all bits but the sign
_INF = 0x7FF0_0000_0000_0000  # the bit pattern of inf: above it, NaN
# Added to a positive double's bit pattern: ~1e-6 relative, above the errors' round-off
# (~1e-13 relative for errors of a pixel, ~1e-12 px absolute: cancellation in du, dv).
_MARGIN = 1 << 32
# _FAST without "nnan" and "ninf": with those LLVM takes a quotient of squares for
# non-negative and drops the sign-bit mask (a negative NaN would then rank lowest).
_FAST_KEEP_NAN = {"reassoc", "contract"}


@njit(cache=True, nogil=True, fastmath=_FAST_KEEP_NAN, error_model="numpy")
def max_sq_dist(xT: np.ndarray, D: np.ndarray, d: np.ndarray) -> float:
    """``max_i |D x_i + d|^2`` over the columns of ``xT`` (3, N), NaN or inf if any is.

    MSSD of one symmetry is its root, with ``D = R_e - R_g R_s``, ``d = t_e - R_g t_s - t_g``.
    """
    x0, x1, x2 = xT[0], xT[1], xT[2]
    # Matrix entries as locals: numba reloads array elements inside the loop otherwise.
    d00, d01, d02, d10, d11, d12, d20, d21, d22 = D.ravel()
    e0, e1, e2 = d
    e = np.empty(xT.shape[1])
    bits = e.view(np.int64)
    top = 0
    for i in range(xT.shape[1]):
        a = d00 * x0[i] + d01 * x1[i] + d02 * x2[i] + e0
        b = d10 * x0[i] + d11 * x1[i] + d12 * x2[i] + e1
        c = d20 * x0[i] + d21 * x1[i] + d22 * x2[i] + e2
        e[i] = a * a + b * b + c * c
        v = bits[i] & _MAGNITUDE
        top = v if v > top else top
    bits[0] = top
    return e[0]  # the max, from its bit pattern


@njit(cache=True, nogil=True, fastmath=_FAST_KEEP_NAN, error_model="numpy", inline="always")
def _numerator_bound(a0: float, a1: float, a2: float, a3: float, b0: float, b1: float, b2: float,
                     b3: float, c0: float, c1: float, c2: float, h0: float, h1: float, h2: float,
                     we: float, wg: float, g0: float, g1: float, g2: float, q0: float, q1: float,
                     q2: float, g_h: float, qg_h: float, w_scale: float) -> float:
    """``projected_bounds``' bound of ``|u_e w_g - u_g w_e|`` over a box for one image axis
    (estimate row a, GT row b; depths we, wg at the centre c)."""
    ue = a0 * c0 + a1 * c1 + a2 * c2 + a3
    ug = b0 * c0 + b1 * c1 + b2 * c2 + b3
    grad_h = (abs(a0 * wg + q0 * ue - b0 * we - g0 * ug) * h0
              + abs(a1 * wg + q1 * ue - b1 * we - g1 * ug) * h1
              + abs(a2 * wg + q2 * ue - b2 * we - g2 * ug) * h2)
    a_h = abs(a0) * h0 + abs(a1) * h1 + abs(a2) * h2
    b_h = abs(b0) * h0 + abs(b1) * h1 + abs(b2) * h2
    ab_h = abs(a0 - b0) * h0 + abs(a1 - b1) * h1 + abs(a2 - b2) * h2
    return (abs(ue * wg - ug * we) + grad_h + a_h * qg_h + ab_h * g_h
            + 1e-9 * (abs(ue) + abs(ug) + a_h + b_h) * w_scale)


@njit(cache=True, nogil=True, fastmath=_FAST_KEEP_NAN, error_model="numpy")
def projected_bounds(P_e: np.ndarray, P_g: np.ndarray, centre: np.ndarray, half: np.ndarray,
                     out: np.ndarray) -> None:
    """``out[k]``: an upper bound of ``e(x) = |pi(P_e x~) - pi(P_g x~)|^2`` over the box
    ``|x - centre[:, k]| <= half[:, k]`` (per axis; centre and half (3, B)), or inf where the
    box reaches depth 0 in either pose.

    Per image axis the difference is ``N(x) / (w_e w_g)`` with ``N = u_e w_g - u_g w_e``
    quadratic in x: ``N(c + d) = N(c) + grad . d + (a . d)((q - g) . d) + ((a - b) . d)(g . d)``
    (a, b the estimate's and the GT's rows of that axis, g, q their depth rows), so
    ``|N| <= |N(c)| + |grad| . h + (|a| . h)(|q - g| . h) + (|a - b| . h)(|g| . h)``: the
    second-order terms hold the two poses' differences, small where the poses are close.
    The depths are at least ``w(c) - |row| . h``. Round-off (~1e-15 of the products, in any
    order of summation) is covered by a slack of 1e-9 of an upper bound of them.
    One loop over the boxes, vectorised across them.
    """
    g0, g1, g2, g3 = P_e[2, 0], P_e[2, 1], P_e[2, 2], P_e[2, 3]
    q0, q1, q2, q3 = P_g[2, 0], P_g[2, 1], P_g[2, 2], P_g[2, 3]
    ea00, ea01, ea02, ea03, ea10, ea11, ea12, ea13 = P_e[0, 0], P_e[0, 1], P_e[0, 2], P_e[0, 3], \
        P_e[1, 0], P_e[1, 1], P_e[1, 2], P_e[1, 3]
    gb00, gb01, gb02, gb03, gb10, gb11, gb12, gb13 = P_g[0, 0], P_g[0, 1], P_g[0, 2], P_g[0, 3], \
        P_g[1, 0], P_g[1, 1], P_g[1, 2], P_g[1, 3]
    cx, cy, cz, hx, hy, hz = centre[0], centre[1], centre[2], half[0], half[1], half[2]
    for k in range(out.shape[0]):
        c0, c1, c2, h0, h1, h2 = cx[k], cy[k], cz[k], hx[k], hy[k], hz[k]
        we = g0 * c0 + g1 * c1 + g2 * c2 + g3
        wg = q0 * c0 + q1 * c1 + q2 * c2 + q3
        g_h = abs(g0) * h0 + abs(g1) * h1 + abs(g2) * h2
        q_h = abs(q0) * h0 + abs(q1) * h1 + abs(q2) * h2
        qg_h = abs(q0 - g0) * h0 + abs(q1 - g1) * h1 + abs(q2 - g2) * h2
        we_min, wg_min = we - g_h, wg - q_h
        w_scale = abs(we) + abs(wg) + g_h + q_h
        nu = _numerator_bound(ea00, ea01, ea02, ea03, gb00, gb01, gb02, gb03, c0, c1, c2, h0, h1,
                              h2, we, wg, g0, g1, g2, q0, q1, q2, g_h, qg_h, w_scale)
        nv = _numerator_bound(ea10, ea11, ea12, ea13, gb10, gb11, gb12, gb13, c0, c1, c2, h0, h1,
                              h2, we, wg, g0, g1, g2, q0, q1, q2, g_h, qg_h, w_scale)
        den = we_min * wg_min * (1.0 - 1e-9)
        bound = (nu * nu + nv * nv) / (den * den) * (1.0 + 1e-9)
        out[k] = bound if (we_min > 0.0 and wg_min > 0.0) else np.inf


@njit(cache=True, nogil=True, fastmath=_FAST_KEEP_NAN, error_model="numpy", inline="always")
def _projected_error(p: float, q: float, r: float, P: tuple) -> float:
    """``|pi(P_e x~) - pi(P_g x~)|^2`` at x = (p, q, r), P the 24 entries of P_e and P_g (row
    major): the two projections over their common denominator, one division."""
    a00, a01, a02, a03, a10, a11, a12, a13, a20, a21, a22, a23, \
        b00, b01, b02, b03, b10, b11, b12, b13, b20, b21, b22, b23 = P
    we = a20 * p + a21 * q + a22 * r + a23
    wg = b20 * p + b21 * q + b22 * r + b23
    du = (a00 * p + a01 * q + a02 * r + a03) * wg - (b00 * p + b01 * q + b02 * r + b03) * we
    dv = (a10 * p + a11 * q + a12 * r + a13) * wg - (b10 * p + b11 * q + b12 * r + b13) * we
    den = we * wg
    return (du * du + dv * dv) / (den * den)


@njit(cache=True, nogil=True, fastmath=_FAST_KEEP_NAN, error_model="numpy")
def worst_projected(xT: np.ndarray, P_e: np.ndarray, P_g: np.ndarray, bound: int,
                    centre: np.ndarray, half: np.ndarray, probe: np.ndarray) -> tuple[int, int]:
    """The vertex farthest from itself under the 3x4 projections ``K [R | t]`` P_e and P_g
    (NaN and inf count as farthest), the argmax of ``e_i = |pi(P_e x~_i) - pi(P_g x~_i)|^2``,
    and the bit pattern of its e_i; or (-1, -1) as soon as a vertex is known to exceed
    ``bound`` (a bit pattern; _MAGNITUDE: none).

    The vertices come in blocks of PROJECTED_BLOCK, block k in the box
    ``centre[:, k] +- half[:, k]`` (see ``pose_error.ModelPoints.projection``). The max over the ``probe`` vertices is a
    floor under the max; a block whose bound (:func:`projected_bounds`) is below it (by 1e-6, far
    above round-off) cannot hold the max and is skipped, so only the blocks near the worst
    vertex are measured (a tenth to a third of a real model's blocks). Each measured block
    gives its errors exactly as a pass over every vertex would: the same argmax.

    One division per vertex (the two projections over a common denominator), so the loop
    vectorises; the relative round-off (~1e-13) only matters for picking the worst vertex,
    whose distance :func:`proj_dist_at` then measures as the definition does.
    """
    x0, x1, x2 = xT[0], xT[1], xT[2]
    a00, a01, a02, a03, a10, a11, a12, a13, a20, a21, a22, a23 = P_e.ravel()
    b00, b01, b02, b03, b10, b11, b12, b13, b20, b21, b22, b23 = P_g.ravel()
    P = (a00, a01, a02, a03, a10, a11, a12, a13, a20, a21, a22, a23,
         b00, b01, b02, b03, b10, b11, b12, b13, b20, b21, b22, b23)
    e = np.empty(PROJECTED_BLOCK)
    bits = e.view(np.int64)
    floor = 0.0
    for j in range(probe.shape[0]):
        i = probe[j]
        e[0] = _projected_error(x0[i], x1[i], x2[i], P)
        if bits[0] & _MAGNITUDE > bound:  # a vertex already beyond the bound
            return -1, -1
        # NaN or inf: no floor (such a vertex is in a block whose bound is inf, never skipped)
        floor = max(floor, e[0]) if e[0] <= 1e300 else np.inf
    n_blocks = centre.shape[1]
    block_bound = np.zeros(n_blocks)  # 0: measure every block (no floor)
    skip_below = floor * (1.0 - 1e-6) if floor < np.inf else 0.0
    if skip_below > 0.0:
        projected_bounds(P_e, P_g, centre, half, block_bound)
    n = xT.shape[1]
    best, best_i = -1, 0
    for k in range(n_blocks):
        lo = k * PROJECTED_BLOCK
        if block_bound[k] < skip_below:
            continue
        count = min(PROJECTED_BLOCK, n - lo)
        top = 0
        for m in range(np.uint64(0), np.uint64(count)):
            i = np.uint64(lo) + m
            e[m] = _projected_error(x0[i], x1[i], x2[i], P)
            v = bits[m] & _MAGNITUDE
            top = v if v > top else top
        if top > bound:
            return -1, -1
        if top > best:  # a new max: its first vertex, while the block is in the buffer
            best = top
            for m in range(count):
                if bits[m] & _MAGNITUDE == top:
                    best_i = lo + m
                    break
    return best_i, best


@njit(cache=True, nogil=True, error_model="numpy")
def proj_dist_at(xT: np.ndarray, i: int, P_e: np.ndarray, P_g: np.ndarray) -> float:
    """``|pi(P_e x~_i) - pi(P_g x~_i)|`` (px) of vertex i: each point projected, then subtracted."""
    p, q, r = xT[0, i], xT[1, i], xT[2, i]
    we = P_e[2, 0] * p + P_e[2, 1] * q + P_e[2, 2] * r + P_e[2, 3]
    wg = P_g[2, 0] * p + P_g[2, 1] * q + P_g[2, 2] * r + P_g[2, 3]
    du = (P_e[0, 0] * p + P_e[0, 1] * q + P_e[0, 2] * r + P_e[0, 3]) / we \
        - (P_g[0, 0] * p + P_g[0, 1] * q + P_g[0, 2] * r + P_g[0, 3]) / wg
    dv = (P_e[1, 0] * p + P_e[1, 1] * q + P_e[1, 2] * r + P_e[1, 3]) / we \
        - (P_g[1, 0] * p + P_g[1, 1] * q + P_g[1, 2] * r + P_g[1, 3]) / wg
    return math.sqrt(du * du + dv * dv)


FIRST = 8  # neighbours per site in adi_sum's table: the 32-byte second half of its row
TABLE = 8  # the uint32 column of a row (see walk_sites) where that table starts


def first_neighbours(indptr: np.ndarray, indices: np.ndarray, length2: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Each site's first FIRST Delaunay neighbours as (U, FIRST) uint32 indices, and the
    squared length of the first neighbour not in the table (U,), inf where there is none.

    A walk step reads all FIRST at once (no branch per neighbour), and reads the CSR list
    past them only when that next length is below its bound. A site with fewer neighbours is
    padded with index U, the NaN row that :func:`walk_sites` appends (never closer than any).
    """
    count = np.diff(indptr)
    k = np.arange(FIRST)
    have = k[None, :] < count[:, None]
    at = np.minimum(indptr[:-1, None] + k[None, :], len(indices) - 1)
    first = np.where(have, indices[at], len(count))
    next_length2 = np.full(len(count), np.inf)
    more = count > FIRST
    next_length2[more] = length2[indptr[:-1][more] + FIRST]
    return np.ascontiguousarray(first, dtype=np.uint32), next_length2


def walk_sites(sites: np.ndarray, nearest_length2: np.ndarray, first: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
    """``adi_sum``'s rows of the sites: one 64-byte cache line a site, and a last row where
    ``first_neighbours`` pads; returned as two views of the same memory.

    As float64 (U + 1, 8): the site (U, 3), the squared distance to its nearest other site
    (``nearest_length2``, its first Delaunay neighbour's), then the table's 32 bytes; as uint32
    (U + 1, 16): from column TABLE on, the site's tabled neighbours ``first`` (U, FIRST). A step
    reads the neighbours' rows for their distances, and so has the row of the one it moves to,
    with that site's own neighbours, already in the cache. The last row is NaN, its
    neighbours itself (never closer than any).
    """
    n = len(sites)
    words = np.zeros((n + 1, TABLE + FIRST), np.uint32)  # 64 bytes: 4 float64, FIRST uint32
    rows = words.view(np.float64)
    rows[:-1, :3] = sites
    rows[:-1, 3] = nearest_length2
    rows[-1, :4] = np.nan
    words[:-1, TABLE:] = first
    words[-1, TABLE:] = n
    return rows, words


@njit(cache=True, nogil=True)
def _scan(ids: np.ndarray, lengths2: np.ndarray, start: int, stop: int, sites: np.ndarray,
          y0: float, y1: float, y2: float, cur: int, dc: float, second: float,
          limit2: float) -> tuple[int, float, float]:
    """The scan of ``adi_sum``'s walk past the tabled neighbours: over ``ids[start:stop]``
    (sorted by squared length ``lengths2``, read up to the first ``>= limit2``) of site
    ``cur`` at squared distance ``dc`` from y, the first closer one, with its distance, or
    ``cur`` again; and ``second`` lowered to the least distance of those read (the
    second-nearest candidate)."""
    for k in range(start, stop):
        if lengths2[k] >= limit2:  # a return, not a break: with a break the walk ran 0.85x
            return cur, dc, second
        j = ids[k]
        p, q, r = sites[j, 0] - y0, sites[j, 1] - y1, sites[j, 2] - y2
        dj = p * p + q * q + r * r
        if dj < dc:
            return j, dj, second
        second = min(second, dj)
    return cur, dc, second


@njit(cache=True, nogil=True)
def adi_sum(x: np.ndarray, site_of: np.ndarray, sites: np.ndarray, indptr: np.ndarray,
            indices: np.ndarray, length2: np.ndarray, first: np.ndarray, next_length2: np.ndarray,
            grid: np.ndarray, lo: np.ndarray,
            inv_h: float, M: np.ndarray, b: np.ndarray, R_e: np.ndarray, t_e: np.ndarray,
            R_g: np.ndarray, t_g: np.ndarray, kappa: float, slack: float
            ) -> tuple[float, np.ndarray, np.ndarray]:
    """``sum_i min_j |R_e s_j + t_e - (R_g x_i + t_g)|``: N times ADI, by walking a Delaunay graph.

    ``x`` (N, 3) are the model's vertices, ``sites`` (U + 1, 8) its distinct vertices, each
    with the squared distance to its nearest other site (``site_of[i]`` the site of vertex i),
    and a last row of NaN (the table's padding), ``indptr``/``indices`` their Delaunay
    neighbours sorted by squared edge length ``length2``; ``first`` (U + 1, 16) the same rows
    as uint32, whose columns TABLE on hold the first FIRST neighbours per site (see
    ``walk_sites``), and ``next_length2`` the squared length of the next (see
    ``first_neighbours``), ``grid``
    the nearest site of each cell centre of a box ``lo + (k + 1/2) / inv_h``. The GT-posed
    vertex i is first taken into the estimate's model frame, ``y = M x_i + b``
    (``M = R_e^-1 R_g``), where the metric is Euclidean up to the singular values of R_e
    (ratio ``kappa``).

    The nearest site of y is exact: a site none of whose Delaunay neighbours is closer is the
    nearest (its Voronoi cell is bounded by exactly those bisectors), so a greedy walk from a
    close start (vertex i's own site, or the grid cell's where that is far) ends on it. Each
    step reads the current site c's tabled neighbours and moves to the closest if it is
    closer than c. Where none is, the rest of c's list is read only up to the first
    ``L >= (1 + kappa) |y - c| + slack``: a neighbour at edge length L is at least
    L - |y - c| from y, so none beyond can be closer, nor within ``kappa`` of c; where the
    bound is below even the nearest other site's distance, c is settled without a read. The
    second-nearest site is a Delaunay neighbour of the nearest, so the last step also tells
    whether another site is within ``kappa`` (plus ``slack``) of the nearest: then the
    camera-frame nearest could be that one, and the vertex is returned as unsure for the
    caller to settle (a neighbour read beyond the bound can only add such vertices, never
    hide one). Returns the sum of camera-frame distances to the chosen sites, the unsure
    vertices and the site counted for each of them.
    """
    n = x.shape[0]
    gx, gy, gz = grid.shape
    total = 0.0
    unsure = np.empty(n, np.int64)
    nearest = np.empty(n, np.int64)
    n_unsure = 0
    far = 1.0 / (inv_h * inv_h)  # (grid cell size)^2
    # Squared forms without square roots: (a d + s)^2 <= (1 + 1e-6) a^2 d^2 + (1 + 1e6) s^2.
    stop_a, stop_b = (1.0 + kappa) ** 2 * (1.0 + 1e-6), slack * slack * (1.0 + 1e6)
    tie_a = kappa * kappa * (1.0 + 1e-6)
    # Matrix entries as locals: numba reloads array elements inside the loop otherwise.
    m00, m01, m02, m10, m11, m12, m20, m21, m22 = M.ravel()
    b0, b1, b2 = b
    e00, e01, e02, e10, e11, e12, e20, e21, e22 = R_e.ravel()
    g00, g01, g02, g10, g11, g12, g20, g21, g22 = R_g.ravel()
    # Both translations enter as their difference: R_e s + t_e - (R_g x + t_g).
    d0, d1_, d2 = t_e[0] - t_g[0], t_e[1] - t_g[1], t_e[2] - t_g[2]
    for i in range(n):
        x0, x1, x2 = x[i, 0], x[i, 1], x[i, 2]
        y0 = m00 * x0 + m01 * x1 + m02 * x2 + b0
        y1 = m10 * x0 + m11 * x1 + m12 * x2 + b1
        y2 = m20 * x0 + m21 * x1 + m22 * x2 + b2
        # Start: the vertex's own site, else (far from it) the grid cell's nearest site. Not
        # the previous vertex's nearest: that ties each vertex's walk to the one before, and
        # the walks overlap in the CPU without it (1.04-1.21x at small errors, measured).
        cur = site_of[i]
        p, q, r = sites[cur, 0] - y0, sites[cur, 1] - y1, sites[cur, 2] - y2
        dc = p * p + q * q + r * r
        if dc > far:
            gi = min(max(int((y0 - lo[0]) * inv_h), 0), gx - 1)
            gj = min(max(int((y1 - lo[1]) * inv_h), 0), gy - 1)
            gk = min(max(int((y2 - lo[2]) * inv_h), 0), gz - 1)
            g = grid[gi, gj, gk]
            p, q, r = sites[g, 0] - y0, sites[g, 1] - y1, sites[g, 2] - y2
            dg = p * p + q * q + r * r
            if dg < dc:
                cur, dc = g, dg
        second = np.inf
        while True:
            if stop_a * dc + stop_b <= sites[cur, 3]:  # no other site within the bound: done
                break
            # One step: the FIRST tabled neighbours at once, moving to the closest (steepest
            # descent, one branch per step rather than one per neighbour read).
            best, at = np.inf, cur
            for k in range(FIRST):
                j = first[cur, TABLE + k]
                p, q, r = sites[j, 0] - y0, sites[j, 1] - y1, sites[j, 2] - y2
                dj = p * p + q * q + r * r
                closer = dj < best  # False for the NaN padding
                at = j if closer else at
                best = dj if closer else best
            if best < dc:
                cur, dc = at, best
                continue
            second = best
            limit2 = stop_a * dc + stop_b  # >= ((1 + kappa) |y - c| + slack)^2
            if next_length2[cur] < limit2:  # rare: the bound reaches past the table
                nxt, dc, second = _scan(indices, length2, indptr[cur] + FIRST,
                                        indptr[cur + 1], sites, y0, y1, y2, cur, dc, second,
                                        limit2)
                if nxt != cur:
                    cur = nxt
                    continue
            break
        # The camera-frame distance, computed as the metric defines it.
        s0, s1, s2 = sites[cur, 0], sites[cur, 1], sites[cur, 2]
        p = (e00 * s0 + e01 * s1 + e02 * s2) - (g00 * x0 + g01 * x1 + g02 * x2) + d0
        q = (e10 * s0 + e11 * s1 + e12 * s2) - (g10 * x0 + g11 * x1 + g12 * x2) + d1_
        r = (e20 * s0 + e21 * s1 + e22 * s2) - (g20 * x0 + g21 * x1 + g22 * x2) + d2
        total += math.sqrt(p * p + q * q + r * r)
        if second <= tie_a * dc + stop_b:  # another site within kappa (+ slack): settle later
            unsure[n_unsure] = i
            nearest[n_unsure] = cur
            n_unsure += 1
    return total, unsure[:n_unsure], nearest[:n_unsure]


# --------------------------------------------------------------------------- many poses
# One call for all the poses of one object: the per-call costs of Python (checks, dispatch)
# are paid once per batch instead of once per pose and metric.

@njit(cache=True, nogil=True)
def add_sums(xT: np.ndarray, R_e: np.ndarray, t_e: np.ndarray, R_g: np.ndarray,
             t_g: np.ndarray, out: np.ndarray) -> None:
    """``out[k] = add_sum(xT, R_e[k], t_e[k], R_g[k], t_g[k])`` for every pose k."""
    for k in range(R_e.shape[0]):
        out[k] = add_sum(xT, R_e[k], t_e[k], R_g[k], t_g[k])


@njit(cache=True, nogil=True)
def mssd_many(xT: np.ndarray, D: np.ndarray, d: np.ndarray, out: np.ndarray) -> None:
    """``out[k] = min_s max_i |D[k, s] x_i + d[k, s]|``: MSSD of pose k over S symmetries."""
    for k in range(D.shape[0]):
        best = np.inf
        for s in range(D.shape[1]):
            best = min(best, max_sq_dist(xT, D[k, s], d[k, s]))
        out[k] = math.sqrt(best)


@njit(cache=True, nogil=True)
def _min_over_symmetries(xT: np.ndarray, P_e: np.ndarray, P_g: np.ndarray, centre: np.ndarray,
                         half: np.ndarray, probe: np.ndarray) -> float:
    """``min_s max_i |pi(P_e x~_i) - pi(P_g[s] x~_i)|``: MSPD over the GT projections P_g[s].

    A symmetry is dropped as soon as a vertex is farther off (by a margin for round-off) than
    the worst of a symmetry measured before: it cannot be the minimum. With the identity
    first and an estimate near it, the others take a block or so.
    """
    best, bound = np.inf, _MAGNITUDE
    for s in range(P_g.shape[0]):
        i, top = worst_projected(xT, P_e, P_g[s], bound, centre, half, probe)
        if i >= 0:
            best = min(best, proj_dist_at(xT, i, P_e, P_g[s]))
            if top < _INF:  # NaN or inf bounds nothing
                bound = min(bound, top + _MARGIN)
    return best


@njit(cache=True, nogil=True)
def mspd_many(xT: np.ndarray, P_e: np.ndarray, P_g: np.ndarray, centre: np.ndarray,
              half: np.ndarray, probe: np.ndarray, out: np.ndarray) -> None:
    """``out[k] = min_s max_i |pi(P_e[k] x~_i) - pi(P_g[k, s] x~_i)|``: MSPD of pose k (the
    vertices in blocks, see :func:`worst_projected`)."""
    for k in range(P_e.shape[0]):
        out[k] = _min_over_symmetries(xT, P_e[k], P_g[k], centre, half, probe)


# --------------------------------------------------------------------------- one pose
# One call per metric and pose with the poses as given: the GT side under each symmetry is
# formed here, and the inputs' shapes and values are checked here (a negative result says
# which check failed: the caller then names the bad input). A call costs a few microseconds
# instead of the dozen numpy operations it would take in Python, which dominate a small
# model's metrics.
#
# They take the caller's arrays, so each is compiled for one signature only: float64 arrays
# of any layout, read-only or not (and the model points C-contiguous, as they always are).
# numba's dispatch refuses other types with TypeError, where a lazily compiled kernel would
# compile a specialisation for each layout met; the caller needs to check no more than the
# array type, dtype and dimensions (to skip the ~80 us a refused dispatch costs).

BAD_POSE = -1.0  # a pose input is not 3x3 / 3 or not finite
BAD_CAMERA = -2.0  # K fails the test of pose_error._camera

_POINTS = types.Array(types.float64, 2, "C", readonly=True)  # writable arrays convert too
_MAT = types.Array(types.float64, 2, "A", readonly=True)  # any strides: e.g. a transposed R
_VEC = types.Array(types.float64, 1, "A", readonly=True)
_MATS = types.Array(types.float64, 3, "A", readonly=True)
_INDICES = types.Array(types.int64, 1, "C", readonly=True)


@njit(cache=True, nogil=True)
def poses_ok(R_e: np.ndarray, t_e: np.ndarray, R_g: np.ndarray, t_g: np.ndarray) -> bool:
    """Whether both rotations are 3x3 and both translations 3, and all 24 numbers finite
    (no fastmath here: NaN must count)."""
    if not (R_e.shape == R_g.shape == (3, 3) and t_e.shape == t_g.shape == (3,)):
        return False
    for i in range(3):
        if not (math.isfinite(t_e[i]) and math.isfinite(t_g[i])):
            return False
        for j in range(3):
            if not (math.isfinite(R_e[i, j]) and math.isfinite(R_g[i, j])):
                return False
    return True


@njit(cache=True, nogil=True)
def is_camera(K: np.ndarray) -> bool:
    """Whether K is 3x3 and finite with positive focal lengths and last row 0 0 1 (to 1e-8):
    the test of ``pose_error._camera``, which raises the error."""
    if K.shape != (3, 3):
        return False
    for i in range(3):
        for j in range(3):
            if not math.isfinite(K[i, j]):
                return False
    return (K[0, 0] > 0.0 and K[1, 1] > 0.0 and abs(K[2, 0]) <= 1e-8 and abs(K[2, 1]) <= 1e-8
            and abs(K[2, 2] - 1.0) <= 1e-8)


@njit(cache=True, nogil=True)
def _gt_under_symmetry(R_g: np.ndarray, t_g: np.ndarray, R_s: np.ndarray, t_s: np.ndarray,
                       A: np.ndarray, c: np.ndarray) -> None:
    """``A = R_g R_s``, ``c = R_g t_s + t_g``: the GT pose composed with one symmetry."""
    for i in range(3):
        for j in range(3):
            A[i, j] = R_g[i, 0] * R_s[0, j] + R_g[i, 1] * R_s[1, j] + R_g[i, 2] * R_s[2, j]
        c[i] = R_g[i, 0] * t_s[0] + R_g[i, 1] * t_s[1] + R_g[i, 2] * t_s[2] + t_g[i]


def _add_one(xT: np.ndarray, R_e: np.ndarray, t_e: np.ndarray, R_g: np.ndarray,
             t_g: np.ndarray) -> float:
    """ADD of one pose pair as given (BAD_POSE if a pose input is refused)."""
    if not poses_ok(R_e, t_e, R_g, t_g):
        return BAD_POSE
    return add_sum(xT, R_e, t_e, R_g, t_g) / xT.shape[1]


def _mssd_one(xT: np.ndarray, R_e: np.ndarray, t_e: np.ndarray, R_g: np.ndarray,
              t_g: np.ndarray, Rs: np.ndarray, ts: np.ndarray) -> float:
    """MSSD of one pose pair over the symmetries ``(Rs, ts)`` (BAD_POSE if a pose input is
    refused)."""
    if not poses_ok(R_e, t_e, R_g, t_g):
        return BAD_POSE
    D, d = np.empty((3, 3)), np.empty(3)
    best = np.inf
    for s in range(Rs.shape[0]):
        _gt_under_symmetry(R_g, t_g, Rs[s], ts[s], D, d)
        for i in range(3):  # R_e x + t_e - (A x + c) = (R_e - A) x + (t_e - c)
            for j in range(3):
                D[i, j] = R_e[i, j] - D[i, j]
            d[i] = t_e[i] - d[i]
        best = min(best, max_sq_dist(xT, D, d))
    return math.sqrt(best)


@njit(cache=True, nogil=True)
def _projection(K: np.ndarray, R: np.ndarray, t: np.ndarray, P: np.ndarray) -> None:
    """``P = K [R | t]`` (3 x 4)."""
    for i in range(3):
        for j in range(3):
            P[i, j] = K[i, 0] * R[0, j] + K[i, 1] * R[1, j] + K[i, 2] * R[2, j]
        P[i, 3] = K[i, 0] * t[0] + K[i, 1] * t[1] + K[i, 2] * t[2]


def _mspd_one(xT: np.ndarray, R_e: np.ndarray, t_e: np.ndarray, R_g: np.ndarray,
              t_g: np.ndarray, Rs: np.ndarray, ts: np.ndarray, centre: np.ndarray,
              half: np.ndarray, probe: np.ndarray, K: np.ndarray) -> float:
    """MSPD of one pose pair with intrinsics K over the symmetries ``(Rs, ts)`` (BAD_CAMERA if
    K is refused, else BAD_POSE if a pose input is)."""
    if not is_camera(K):
        return BAD_CAMERA
    if not poses_ok(R_e, t_e, R_g, t_g):
        return BAD_POSE
    P_e, P_g = np.empty((3, 4)), np.empty((Rs.shape[0], 3, 4))
    A, c = np.empty((3, 3)), np.empty(3)
    _projection(K, R_e, t_e, P_e)
    for s in range(Rs.shape[0]):
        _gt_under_symmetry(R_g, t_g, Rs[s], ts[s], A, c)
        _projection(K, A, c, P_g[s])
    return _min_over_symmetries(xT, P_e, P_g, centre, half, probe)


SINGULAR = -3.0  # adi_frame: R_est is (numerically) singular


def _adi_frame(R_e: np.ndarray, t_e: np.ndarray, R_g: np.ndarray, t_g: np.ndarray,
               M: np.ndarray, b: np.ndarray) -> float:
    """The estimate's model frame for ADI: ``y = M x + b`` with ``M = R_e^-1 R_g`` and
    ``b = R_e^-1 (t_g - t_e)`` written to M and b, and the ratio kappa of R_e's singular
    values returned (BAD_POSE if a pose input is refused, SINGULAR if R_e is singular)."""
    if not poses_ok(R_e, t_e, R_g, t_g):
        return BAD_POSE
    sigma = np.linalg.svd(np.ascontiguousarray(R_e))[1]
    if not sigma[2] > 1e-6 * sigma[0]:
        return SINGULAR
    inv = np.linalg.inv(np.ascontiguousarray(R_e))
    for i in range(3):
        b[i] = 0.0
        for j in range(3):
            M[i, j] = inv[i, 0] * R_g[0, j] + inv[i, 1] * R_g[1, j] + inv[i, 2] * R_g[2, j]
            b[i] += inv[i, j] * (t_g[j] - t_e[j])
    return sigma[0] / sigma[2] * (1.0 + 1e-12)


_OUT_MAT = types.Array(types.float64, 2, "C")
_OUT_VEC = types.Array(types.float64, 1, "C")

class _CompiledOnFirstCall:
    """A one-pose kernel compiled (or loaded from numba's cache) on its first call, like the
    other kernels. With its signature given, numba compiles a kernel at once, which at import
    would cost every importer of this module."""

    def __init__(self, signature: Any, fn: Any) -> None:
        self.signature, self.fn, self.kernel = signature, fn, None
        self.__doc__, self.__name__ = fn.__doc__, fn.__name__.lstrip("_")

    @property
    def signatures(self) -> list[Any]:
        """The signatures compiled so far (numba's dispatcher attribute): one once called."""
        return [] if self.kernel is None else self.kernel.signatures

    def __call__(self, *args: Any) -> float:
        if self.kernel is None:
            self.kernel = njit(self.signature, cache=True, nogil=True)(self.fn)
        return self.kernel(*args)


adi_frame = _CompiledOnFirstCall(types.float64(_MAT, _VEC, _MAT, _VEC, _OUT_MAT, _OUT_VEC), _adi_frame)
add_one = _CompiledOnFirstCall(types.float64(_POINTS, _MAT, _VEC, _MAT, _VEC), _add_one)
mssd_one = _CompiledOnFirstCall(types.float64(_POINTS, _MAT, _VEC, _MAT, _VEC, _MATS, _MAT), _mssd_one)
mspd_one = _CompiledOnFirstCall(types.float64(_POINTS, _MAT, _VEC, _MAT, _VEC, _MATS, _MAT, _POINTS,
                                              _POINTS, _INDICES, _MAT), _mspd_one)
