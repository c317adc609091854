"""Numba kernels of the CPU tile rasteriser: per-Gaussian setup, tile binning, forward and backward.

Conventions: pixel ``(x, y)`` has its centre at ``(x + 0.5, y + 0.5)``; Gaussians arrive sorted front
to back ("rank" order), so every per-tile list is in depth order by construction.

Packed per-Gaussian row (``PACK`` floats, see the ``P_*`` indices): mean, conic, opacity, colour, depth,
and the per-row span parameters of the ellipse outside which alpha < 1/255.

All arithmetic is float64 whatever the caller's dtype: one compiled specialisation per kernel (numba
compiles are slow) and no dtype-dependent threshold decisions. The per-pixel alpha evaluation avoids
``fastmath``: the backward pass re-evaluates each (pixel, Gaussian) pair and must reach bit-identical
skip / blend decisions to the forward pass.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

TILE = 16
P_MX, P_MY, P_A, P_B, P_C, P_O, P_R, P_G, P_BL, P_Z, P_FLOOR, P_SLOPE, P_HW0, P_HW2 = range(14)
PACK = 14
N_GRAD = 10  # d/d(mx, my, a, b, c, opacity, r, g, b, depth)
MAX_ALPHA = 0.99
MIN_ALPHA = 1.0 / 255.0
MIN_T = 1e-4


@njit(parallel=True, cache=True)
def setup_gaussians(means2d, conics, opacities, colors, depths, radii, order, width, height):
    """Pack the Gaussians in ``order`` (front to back) and find the pixels each one can touch.

    A Gaussian may touch a pixel only inside the tiles its 3-sigma square overlaps (the reference's
    tile culling) *and* inside the ellipse where ``o * exp(power) >= 1/255``: no pixel outside it can
    pass the reference's alpha threshold, so skipping those pixels is exact. The ellipse is
    ``power >= floor`` with ``floor = -log(255 o)`` lowered by a relative 1e-5, so rounding can never
    exclude a pixel the exact test would accept; per row it spans ``slope * dy +- sqrt(hw0 - hw2 dy^2)``
    around the mean (dy = row centre - mean).

    Returns:
        packed: (M, PACK) rows in rank order.
        rects: (M, 4) int32 pixel box [x0, x1) x [y0, y1), empty where the Gaussian cannot contribute.
    """
    m = order.shape[0]
    packed = np.zeros((m, PACK))
    rects = np.zeros((m, 4), np.int32)
    tiles_x = (width + TILE - 1) // TILE
    tiles_y = (height + TILE - 1) // TILE
    for k in prange(m):
        i = order[k]
        mx, my = means2d[i, 0], means2d[i, 1]
        a, b, c = conics[i, 0], conics[i, 1], conics[i, 2]
        o = opacities[i]
        packed[k, P_MX] = mx
        packed[k, P_MY] = my
        packed[k, P_A] = a
        packed[k, P_B] = b
        packed[k, P_C] = c
        packed[k, P_O] = o
        packed[k, P_R] = colors[i, 0]
        packed[k, P_G] = colors[i, 1]
        packed[k, P_BL] = colors[i, 2]
        packed[k, P_Z] = depths[i]
        packed[k, P_FLOOR] = -np.inf
        det = a * c - b * b
        if not (o >= MIN_ALPHA and det > 0.0 and a > 0.0):
            continue
        # alpha >= 1/255  <=>  power >= -log(255 o) =: -q  <=>  d^T conic d <= 2 q
        q = max(math.log(o / MIN_ALPHA), 0.0) * (1.0 + 1e-5) + 1e-6
        packed[k, P_FLOOR] = -q
        packed[k, P_SLOPE] = b / a  # the row's centre is at mx + slope * (mean_y - row_y)
        packed[k, P_HW0] = 2.0 * q / a
        packed[k, P_HW2] = det / (a * a)
        ext_x = math.sqrt(2.0 * q * c / det) * (1.0 + 1e-6) + 1e-6
        ext_y = math.sqrt(2.0 * q * a / det) * (1.0 + 1e-6) + 1e-6
        r = float(radii[i])
        tx0 = min(max(math.floor((mx - r) / TILE), 0.0), tiles_x)
        tx1 = min(max(math.ceil((mx + r) / TILE), 0.0), tiles_x)
        ty0 = min(max(math.floor((my - r) / TILE), 0.0), tiles_y)
        ty1 = min(max(math.ceil((my + r) / TILE), 0.0), tiles_y)
        # pixel centres x + 0.5 within [mx - ext, mx + ext]
        ex0 = min(max(math.ceil(mx - ext_x - 0.5), -1.0), width + 1.0)
        ex1 = min(max(math.floor(mx + ext_x - 0.5) + 1.0, -1.0), width + 1.0)
        ey0 = min(max(math.ceil(my - ext_y - 0.5), -1.0), height + 1.0)
        ey1 = min(max(math.floor(my + ext_y - 0.5) + 1.0, -1.0), height + 1.0)
        x0 = max(int(tx0) * TILE, int(ex0))
        x1 = min(min(int(tx1) * TILE, width), int(ex1))
        y0 = max(int(ty0) * TILE, int(ey0))
        y1 = min(min(int(ty1) * TILE, height), int(ey1))
        if x0 < x1 and y0 < y1:
            rects[k, 0] = x0
            rects[k, 1] = x1
            rects[k, 2] = y0
            rects[k, 3] = y1
    return packed, rects


@njit(parallel=True, cache=True)
def bin_tiles(rects, width, height):
    """Per-tile lists of Gaussian ranks, each in increasing rank (= depth) order.

    The Gaussians arrive sorted by depth, so a stable counting sort by tile id gives the reference's
    (tile, depth) key order without a 64-bit key sort.

    Returns:
        offsets: (n_tiles + 1,) int64 start of each tile's list in ``ids``.
        ids: (n_isect,) int32 ranks.
        starts: (M + 1,) int64 start of each Gaussian's run in the Gaussian-major (rank, then tile row,
            then tile column) order of the same intersections; :func:`gaussian_major_slot` indexes it.
    """
    m = rects.shape[0]
    tiles_x = (width + TILE - 1) // TILE
    n_tiles = tiles_x * ((height + TILE - 1) // TILE)
    per_gauss = np.zeros(m + 1, np.int64)
    for k in prange(m):
        if rects[k, 1] > rects[k, 0]:
            nx = (rects[k, 1] - 1) // TILE - rects[k, 0] // TILE + 1
            ny = (rects[k, 3] - 1) // TILE - rects[k, 2] // TILE + 1
            per_gauss[k + 1] = nx * ny
    starts = np.cumsum(per_gauss)
    tile_of = np.empty(starts[m], np.int32)  # Gaussian-major list of touched tiles
    for k in prange(m):
        if rects[k, 1] > rects[k, 0]:
            j = starts[k]
            for ty in range(rects[k, 2] // TILE, (rects[k, 3] - 1) // TILE + 1):
                for tx in range(rects[k, 0] // TILE, (rects[k, 1] - 1) // TILE + 1):
                    tile_of[j] = ty * tiles_x + tx
                    j += 1
    offsets = np.zeros(n_tiles + 1, np.int64)
    for j in range(tile_of.shape[0]):
        offsets[tile_of[j] + 1] += 1
    offsets = np.cumsum(offsets)
    cursor = offsets[:-1].copy()
    ids = np.empty(tile_of.shape[0], np.int32)
    for k in range(m):
        for j in range(starts[k], starts[k + 1]):
            t = tile_of[j]
            ids[cursor[t]] = k
            cursor[t] += 1
    return offsets, ids, starts


def tile_stride(n_tiles: int) -> int:
    """A step coprime to ``n_tiles``, so that ``i * stride % n_tiles`` visits every tile once."""
    stride = 7919  # prime; far larger steps than the tile-row length keep the visit order scattered
    while math.gcd(stride, n_tiles) != 1:
        stride += 2
    return stride


@njit(cache=True, inline="always")
def _scattered_tile(i, n_tiles, stride):
    """The i-th tile of a scattered visiting order: numba's static schedule hands each thread a
    contiguous range of loop indices, and a scattered range balances busy and empty image regions
    (dynamic scheduling, numba's ``parallel_chunksize``, costs far more here)."""
    return (i * stride) % n_tiles


@njit(cache=True, inline="always")
def _row_span(packed, k, dy, x0, x1):
    """Pixels [lo, hi) of the row at ``dy = mean_y - row centre`` inside Gaussian k's ellipse and [x0, x1)."""
    hw2 = packed[k, P_HW0] - packed[k, P_HW2] * dy * dy
    if hw2 < 0.0:
        return x0, x0
    hw = math.sqrt(hw2)
    centre = packed[k, P_MX] + packed[k, P_SLOPE] * dy - 0.5
    lo = max(math.ceil(centre - hw - 1e-9), x0 - 1.0)
    hi = min(math.floor(centre + hw + 1e-9) + 1.0, x1 + 1.0)
    return max(x0, int(lo)), min(x1, int(hi))


@njit(cache=True, inline="always")
def _alpha(ca, cb, cc, o, floor_p, dx, dy):
    """The reference's alpha of a (pixel, Gaussian) pair, or 0 where it is skipped."""
    power = -0.5 * (ca * dx * dx + cc * dy * dy) - cb * dx * dy
    if power > 0.0 or power < floor_p:
        return 0.0, 0.0
    gauss = math.exp(power)
    alpha = min(MAX_ALPHA, o * gauss)
    if alpha < MIN_ALPHA:
        return 0.0, 0.0
    return alpha, gauss


@njit(parallel=True, cache=True)
def rasterize_forward(packed, rects, offsets, ids, width, height, background, stride):
    """Front-to-back compositing per pixel, parallel over tiles (``stride``: see :func:`tile_stride`).

    Returns:
        rgb: (H, W, 3) blended colour plus T * background.
        depth: (H, W) sum of w_i z_i.
        t_final: (H, W) transmittance left after the last blended Gaussian.
        n_last: (H, W) int32 1 + position in the tile list of the last blended Gaussian (0: none).
        tile_blends: (n_tiles,) int64 number of blended (pixel, Gaussian) pairs per tile.
    """
    tiles_x = (width + TILE - 1) // TILE
    tiles_y = (height + TILE - 1) // TILE
    n_tiles = tiles_x * tiles_y
    rgb = np.empty((height, width, 3))
    depth = np.empty((height, width))
    t_final = np.empty((height, width))
    n_last = np.empty((height, width), np.int32)
    tile_blends = np.zeros(n_tiles, np.int64)
    for i in prange(n_tiles):
        tile = _scattered_tile(i, n_tiles, stride)
        bx = (tile % tiles_x) * TILE
        by = (tile // tiles_x) * TILE
        ex = min(bx + TILE, width)
        ey = min(by + TILE, height)
        n_pix = (ex - bx) * (ey - by)
        trans = np.ones(TILE * TILE)
        acc = np.zeros((TILE * TILE, 4))
        last = np.zeros(TILE * TILE, np.int32)
        done = np.zeros(TILE * TILE, np.bool_)
        n_done = 0
        blends = 0
        start = offsets[tile]
        for j in range(start, offsets[tile + 1]):
            k = ids[j]
            mx, my = packed[k, P_MX], packed[k, P_MY]
            ca, cb, cc, o = packed[k, P_A], packed[k, P_B], packed[k, P_C], packed[k, P_O]
            floor_p = packed[k, P_FLOOR]
            cr, cg, cbl, cz = packed[k, P_R], packed[k, P_G], packed[k, P_BL], packed[k, P_Z]
            x0 = max(rects[k, 0], bx)
            x1 = min(rects[k, 1], ex)
            for py in range(max(rects[k, 2], by), min(rects[k, 3], ey)):
                dy = my - (py + 0.5)
                row = (py - by) * TILE - bx
                lo, hi = _row_span(packed, k, dy, x0, x1)
                for px in range(lo, hi):
                    li = row + px
                    if done[li]:
                        continue
                    alpha, _ = _alpha(ca, cb, cc, o, floor_p, mx - (px + 0.5), dy)
                    if alpha == 0.0:
                        continue
                    t = trans[li]
                    t_next = t * (1.0 - alpha)
                    if t_next < MIN_T:
                        done[li] = True
                        n_done += 1
                        continue
                    w = alpha * t
                    acc[li, 0] += w * cr
                    acc[li, 1] += w * cg
                    acc[li, 2] += w * cbl
                    acc[li, 3] += w * cz
                    trans[li] = t_next
                    last[li] = j - start + 1
                    blends += 1
            if n_done == n_pix:
                break
        tile_blends[tile] = blends
        for py in range(by, ey):
            for px in range(bx, ex):
                li = (py - by) * TILE + (px - bx)
                t = trans[li]
                rgb[py, px, 0] = acc[li, 0] + t * background[0]
                rgb[py, px, 1] = acc[li, 1] + t * background[1]
                rgb[py, px, 2] = acc[li, 2] + t * background[2]
                depth[py, px] = acc[li, 3]
                t_final[py, px] = t
                n_last[py, px] = last[li]
    return rgb, depth, t_final, n_last, tile_blends


@njit(cache=True, inline="always")
def gaussian_major_slot(rects, starts, k, tile, tiles_x):
    """Index of the (Gaussian k, tile) intersection in the Gaussian-major order of :func:`bin_tiles`
    (each Gaussian's tiles row by row), computed from its pixel box instead of stored per intersection."""
    tx0 = rects[k, 0] // TILE
    ty0 = rects[k, 2] // TILE
    nx = (rects[k, 1] - 1) // TILE - tx0 + 1
    return starts[k] + (tile // tiles_x - ty0) * nx + (tile % tiles_x - tx0)


@njit(parallel=True, cache=True)
def rasterize_backward_pass(packed, rects, offsets, ids, starts, width, height, background, t_final, n_last,
                            g_rgb, g_alpha, g_depth, stride, r0, r1, rows, cursor, state_t, state_b, order,
                            out):
    """One pass of the backward: gradients of the Gaussians of ranks [r0, r1), written to ``out``.

    Walks every pixel's contributors back to front (as the reference backward), recovering each
    Gaussian's transmittance T_i by division and keeping the weighted colour already composited
    behind it, B_i = sum_{j > i} c_j w_j, so that dC/dalpha_i = c_i T_i - B_i / (1 - alpha_i).
    The alpha image 1 - T_final and the background term T_final * bg both have
    d/dalpha_i = -+ T_final / (1 - alpha_i). Alpha is re-evaluated exactly as in the forward pass.

    Memory: each (tile, Gaussian) intersection gets its own row of ``rows`` (at its Gaussian-major
    slot, minus ``starts[r0]``), so no two threads ever write the same row (no atomics and no
    per-thread copies of the gradients); each Gaussian's rows are then summed in a fixed order, which
    makes the result independent of the thread count and schedule. A pass covers only the ranks
    [r0, r1), so ``rows`` needs ``starts[r1] - starts[r0]`` rows however many Gaussians there are. The
    caller runs passes from the deepest ranks to the nearest; between passes each tile's per-pixel
    recursion state (T and B) waits in ``state_t`` / ``state_b`` and ``cursor`` holds how far down its
    list it got (-1: not started). With one pass (r0 = 0, r1 = M) those three may be empty.

    Args:
        g_rgb: (H, W, 3), g_alpha: (H, W), g_depth: (H, W) gradients of the loss.
        rows: (>= starts[r1] - starts[r0], N_GRAD) scratch; overwritten.
        cursor: (n_tiles,) int32; state_t: (n_tiles * TILE^2,); state_b: (n_tiles * TILE^2, 4).
        order: (M,) the input row of each rank; ``out[order[k]]`` receives rank k's gradient.
        out: (n_input_rows, N_GRAD) zeros on entry; d/d(mx, my, a, b, c, opacity, r, g, b, depth) on exit.
    """
    tiles_x = (width + TILE - 1) // TILE
    tiles_y = (height + TILE - 1) // TILE
    n_tiles = tiles_x * tiles_y
    base = starts[r0]
    for s in prange(starts[r1] - base):
        for q in range(N_GRAD):
            rows[s, q] = 0.0
    keep_state = cursor.shape[0] > 0 and r0 > 0  # a later pass continues these tiles
    for i in prange(n_tiles):
        tile = _scattered_tile(i, n_tiles, stride)
        bx = (tile % tiles_x) * TILE
        by = (tile // tiles_x) * TILE
        ex = min(bx + TILE, width)
        ey = min(by + TILE, height)
        start = offsets[tile]
        fresh = cursor.shape[0] == 0 or cursor[tile] < 0
        if fresh:
            hi = 0  # the deepest list position any pixel of the tile blended, + 1
            for py in range(by, ey):
                for px in range(bx, ex):
                    hi = max(hi, n_last[py, px])
        else:
            hi = cursor[tile]
        lo = hi  # this pass covers list positions [lo, hi): the ranks in [r0, r1)
        while lo > 0 and ids[start + lo - 1] >= r0:
            lo -= 1
        if lo == hi:
            continue
        trans = np.ones(TILE * TILE)
        last = np.zeros(TILE * TILE, np.int32)
        gpix = np.zeros((TILE * TILE, 4))  # dL/d(r, g, b, depth) of the pixel
        g_final = np.zeros(TILE * TILE)  # T_final * (dL/dalpha_pixel - bg . dL/drgb)
        behind = np.zeros((TILE * TILE, 4))
        for py in range(by, ey):
            for px in range(bx, ex):
                li = (py - by) * TILE + (px - bx)
                last[li] = n_last[py, px]
                gpix[li, 0] = g_rgb[py, px, 0]
                gpix[li, 1] = g_rgb[py, px, 1]
                gpix[li, 2] = g_rgb[py, px, 2]
                gpix[li, 3] = g_depth[py, px]
                bg_dot = (background[0] * g_rgb[py, px, 0] + background[1] * g_rgb[py, px, 1]
                          + background[2] * g_rgb[py, px, 2])
                g_final[li] = t_final[py, px] * (g_alpha[py, px] - bg_dot)
                if fresh:
                    trans[li] = t_final[py, px]
                else:
                    si = tile * TILE * TILE + li
                    trans[li] = state_t[si]
                    for q in range(4):
                        behind[li, q] = state_b[si, q]
        for jj in range(hi - 1, lo - 1, -1):
            k = ids[start + jj]
            mx, my = packed[k, P_MX], packed[k, P_MY]
            ca, cb, cc, o = packed[k, P_A], packed[k, P_B], packed[k, P_C], packed[k, P_O]
            floor_p = packed[k, P_FLOOR]
            cr, cg, cbl, cz = packed[k, P_R], packed[k, P_G], packed[k, P_BL], packed[k, P_Z]
            g_mx = g_my = g_a = g_b = g_c = g_o = g_r = g_g = g_bl = g_z = 0.0
            touched = False
            x0 = max(rects[k, 0], bx)
            x1 = min(rects[k, 1], ex)
            for py in range(max(rects[k, 2], by), min(rects[k, 3], ey)):
                dy = my - (py + 0.5)
                row = (py - by) * TILE - bx
                lo_x, hi_x = _row_span(packed, k, dy, x0, x1)
                for px in range(lo_x, hi_x):
                    li = row + px
                    if jj >= last[li]:
                        continue
                    dx = mx - (px + 0.5)
                    alpha, gauss = _alpha(ca, cb, cc, o, floor_p, dx, dy)
                    if alpha == 0.0:
                        continue
                    touched = True
                    ra = 1.0 / (1.0 - alpha)
                    t = trans[li] * ra
                    trans[li] = t
                    w = alpha * t
                    g0, g1, g2, g3 = gpix[li, 0], gpix[li, 1], gpix[li, 2], gpix[li, 3]
                    g_r += w * g0
                    g_g += w * g1
                    g_bl += w * g2
                    g_z += w * g3
                    b0, b1, b2, b3 = behind[li, 0], behind[li, 1], behind[li, 2], behind[li, 3]
                    g_al = ((cr * t - b0 * ra) * g0 + (cg * t - b1 * ra) * g1 + (cbl * t - b2 * ra) * g2
                            + (cz * t - b3 * ra) * g3 + g_final[li] * ra)
                    behind[li, 0] = b0 + cr * w
                    behind[li, 1] = b1 + cg * w
                    behind[li, 2] = b2 + cbl * w
                    behind[li, 3] = b3 + cz * w
                    raw = o * gauss
                    if raw > MAX_ALPHA:  # alpha clamped at 0.99: no gradient to opacity or shape
                        continue
                    g_o += gauss * g_al
                    g_pow = raw * g_al
                    g_mx -= g_pow * (ca * dx + cb * dy)
                    g_my -= g_pow * (cc * dy + cb * dx)
                    g_a -= g_pow * 0.5 * dx * dx
                    g_b -= g_pow * dx * dy
                    g_c -= g_pow * 0.5 * dy * dy
            if touched:
                gk = rows[gaussian_major_slot(rects, starts, k, tile, tiles_x) - base]
                gk[0] = g_mx
                gk[1] = g_my
                gk[2] = g_a
                gk[3] = g_b
                gk[4] = g_c
                gk[5] = g_o
                gk[6] = g_r
                gk[7] = g_g
                gk[8] = g_bl
                gk[9] = g_z
        if keep_state:
            cursor[tile] = lo  # 0 marks the tile done
        if keep_state and lo > 0:
            for li in range(TILE * TILE):
                si = tile * TILE * TILE + li
                state_t[si] = trans[li]
                for q in range(4):
                    state_b[si, q] = behind[li, q]
    # each rank owns one output row, summed in Gaussian-major order: deterministic
    for k in prange(r0, r1):
        dst = order[k]
        for s in range(starts[k] - base, starts[k + 1] - base):
            for q in range(N_GRAD):
                out[dst, q] += rows[s, q]
