"""Numba kernels of the projection stage: 3D Gaussians -> screen-space ellipses + SH colour, and the
hand-derived backward pass of the same (checked against torch autograd in the tests).

Per Gaussian, in float64 whatever the input dtype: view transform, near cull, quaternion -> rotation,
Sigma = R S S R^T, EWA Jacobian with clamped x/z and y/z, cov2D = J W Sigma W^T J^T + 0.3 I, conic,
3-sigma radius and tile cull, sigmoid opacity (times the antialiasing compensation), SH colour.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from ..geometry import quat_to_rotmat_into
from ..sh import C1, C2, C3, SH_CONSTANTS_F64, sh_basis_into

TILE = 16
NEAR = 0.2
EPS2D = 0.3
AA_FLOOR = 1e-30  # sqrt's argument floor in the antialiasing factor (keeps its derivative finite)


@njit(cache=True)
def _sh_basis_grad(x, y, z, n_coeffs, gx, gy, gz):
    """d basis / d(x, y, z) (direction components treated as independent)."""
    for k in range(n_coeffs):
        gx[k] = 0.0
        gy[k] = 0.0
        gz[k] = 0.0
    if n_coeffs > 1:
        gy[1] = -C1
        gz[2] = C1
        gx[3] = -C1
    if n_coeffs > 4:
        xx, yy, zz = x * x, y * y, z * z
        gx[4], gy[4] = C2[0] * y, C2[0] * x
        gy[5], gz[5] = C2[1] * z, C2[1] * y
        gx[6], gy[6], gz[6] = -2.0 * C2[2] * x, -2.0 * C2[2] * y, 4.0 * C2[2] * z
        gx[7], gz[7] = C2[3] * z, C2[3] * x
        gx[8], gy[8] = 2.0 * C2[4] * x, -2.0 * C2[4] * y
        if n_coeffs > 9:
            gx[9], gy[9] = C3[0] * 6.0 * x * y, C3[0] * (3.0 * xx - 3.0 * yy)
            gx[10], gy[10], gz[10] = C3[1] * y * z, C3[1] * x * z, C3[1] * x * y
            gx[11], gy[11], gz[11] = (-2.0 * C3[2] * x * y, C3[2] * (4.0 * zz - xx - 3.0 * yy),
                                      8.0 * C3[2] * y * z)
            gx[12], gy[12], gz[12] = (-6.0 * C3[3] * x * z, -6.0 * C3[3] * y * z,
                                      C3[3] * (6.0 * zz - 3.0 * xx - 3.0 * yy))
            gx[13], gy[13], gz[13] = (C3[4] * (4.0 * zz - 3.0 * xx - yy), -2.0 * C3[4] * x * y,
                                      8.0 * C3[4] * x * z)
            gx[14], gy[14], gz[14] = 2.0 * C3[5] * x * z, -2.0 * C3[5] * y * z, C3[5] * (xx - yy)
            gx[15], gy[15] = C3[6] * (3.0 * xx - 3.0 * yy), -6.0 * C3[6] * x * y


@njit(parallel=True, cache=True)
def project_forward(means, quats, log_scales, logits, sh, n_coeffs, view, campos, intr, width, height,
                    antialiased):
    """Project every Gaussian; ``intr`` = (fx, fy, cx, cy), ``view`` the (3, 4) world-to-camera rows.

    Returns (float64 unless noted): means2d (N, 2), conics (N, 3), opacities (N,), colors (N, 3),
    depths (N,), radii (N,) int32 with 0 for culled Gaussians (whose other outputs are 0).
    """
    n = means.shape[0]
    fx, fy, cx, cy = intr[0], intr[1], intr[2], intr[3]
    lim_x = 1.3 * 0.5 * width / fx
    lim_y = 1.3 * 0.5 * height / fy
    tiles_x = (width + TILE - 1) // TILE
    tiles_y = (height + TILE - 1) // TILE
    means2d = np.zeros((n, 2))
    conics = np.zeros((n, 3))
    opac = np.zeros(n)
    colors = np.zeros((n, 3))
    depths = np.zeros(n)
    radii = np.zeros(n, np.int32)
    for i in prange(n):
        mwx, mwy, mwz = float(means[i, 0]), float(means[i, 1]), float(means[i, 2])
        tz = view[2, 0] * mwx + view[2, 1] * mwy + view[2, 2] * mwz + view[2, 3]
        if not tz > NEAR:
            continue
        tx = view[0, 0] * mwx + view[0, 1] * mwy + view[0, 2] * mwz + view[0, 3]
        ty = view[1, 0] * mwx + view[1, 1] * mwy + view[1, 2] * mwz + view[1, 3]
        rot = np.empty((3, 3))
        quat_to_rotmat_into(float(quats[i, 0]), float(quats[i, 1]), float(quats[i, 2]), float(quats[i, 3]), rot)
        s0 = math.exp(float(log_scales[i, 0]))
        s1 = math.exp(float(log_scales[i, 1]))
        s2 = math.exp(float(log_scales[i, 2]))
        inv_z = 1.0 / tz
        txz = min(max(tx * inv_z, -lim_x), lim_x)
        tyz = min(max(ty * inv_z, -lim_y), lim_y)
        j00, j02 = fx * inv_z, -fx * txz * inv_z
        j11, j12 = fy * inv_z, -fy * tyz * inv_z
        # u_r = (J W)_r R S, so that cov2D = U U^T
        u00 = u01 = u02 = u10 = u11 = u12 = 0.0
        for c in range(3):
            a0 = j00 * view[0, c] + j02 * view[2, c]
            a1 = j11 * view[1, c] + j12 * view[2, c]
            u00 += a0 * rot[c, 0]
            u01 += a0 * rot[c, 1]
            u02 += a0 * rot[c, 2]
            u10 += a1 * rot[c, 0]
            u11 += a1 * rot[c, 1]
            u12 += a1 * rot[c, 2]
        u00, u01, u02, u10, u11, u12 = u00 * s0, u01 * s1, u02 * s2, u10 * s0, u11 * s1, u12 * s2
        sxx = u00 * u00 + u01 * u01 + u02 * u02
        sxy = u00 * u10 + u01 * u11 + u02 * u12
        syy = u10 * u10 + u11 * u11 + u12 * u12
        a, b, c_ = sxx + EPS2D, sxy, syy + EPS2D
        det = a * c_ - b * b
        if det == 0.0 or not math.isfinite(det):
            continue
        mid = 0.5 * (a + c_)
        radius = math.ceil(3.0 * math.sqrt(mid + math.sqrt(max(0.1, mid * mid - det))))
        mx = fx * tx * inv_z + cx
        my = fy * ty * inv_z + cy
        if not (math.isfinite(mx) and math.isfinite(my)):
            continue
        if (min(max(math.ceil((mx + radius) / TILE), 0.0), tiles_x)
                <= min(max(math.floor((mx - radius) / TILE), 0.0), tiles_x)):
            continue
        if (min(max(math.ceil((my + radius) / TILE), 0.0), tiles_y)
                <= min(max(math.floor((my - radius) / TILE), 0.0), tiles_y)):
            continue
        radii[i] = int(radius)
        means2d[i, 0] = mx
        means2d[i, 1] = my
        conics[i, 0] = c_ / det
        conics[i, 1] = -b / det
        conics[i, 2] = a / det
        depths[i] = tz
        o = 1.0 / (1.0 + math.exp(-float(logits[i])))
        if antialiased:
            o *= math.sqrt(max((sxx * syy - sxy * sxy) / det, AA_FLOOR))
        opac[i] = o
        dx, dy, dz = mwx - campos[0], mwy - campos[1], mwz - campos[2]
        inv_len = 1.0 / math.sqrt(dx * dx + dy * dy + dz * dz)
        basis = np.empty(16)
        sh_basis_into(dx * inv_len, dy * inv_len, dz * inv_len, n_coeffs, SH_CONSTANTS_F64, basis)
        for ch in range(3):
            v = 0.5
            for k in range(n_coeffs):
                v += basis[k] * sh[i, k, ch]
            colors[i, ch] = max(v, 0.0)
    return means2d, conics, opac, colors, depths, radii


@njit(parallel=True, cache=True)
def project_backward(means, quats, log_scales, logits, sh, n_coeffs, view, campos, intr, width, height,
                     antialiased, radii, g_means2d, g_conics, g_opac, g_colors, g_depths):
    """Gradients w.r.t. means, quats, log_scales, logits, sh given those of project_forward's outputs.

    Recomputes the forward quantities per Gaussian instead of storing them. Gradients follow torch's
    conventions at kinks: the x/z clamp and the colour clamp pass gradient at equality.

    Returns arrays shaped (and typed) like the inputs; rows of culled Gaussians are 0.
    """
    n = means.shape[0]
    fx, fy = intr[0], intr[1]
    lim_x = 1.3 * 0.5 * width / fx
    lim_y = 1.3 * 0.5 * height / fy
    g_means = np.zeros_like(means)
    g_quats = np.zeros_like(quats)
    g_scales = np.zeros_like(log_scales)
    g_logits = np.zeros_like(logits)
    g_sh = np.zeros_like(sh)
    for i in prange(n):
        if radii[i] == 0:
            continue
        mwx, mwy, mwz = float(means[i, 0]), float(means[i, 1]), float(means[i, 2])
        tx = view[0, 0] * mwx + view[0, 1] * mwy + view[0, 2] * mwz + view[0, 3]
        ty = view[1, 0] * mwx + view[1, 1] * mwy + view[1, 2] * mwz + view[1, 3]
        tz = view[2, 0] * mwx + view[2, 1] * mwy + view[2, 2] * mwz + view[2, 3]
        qw, qx, qy, qz = float(quats[i, 0]), float(quats[i, 1]), float(quats[i, 2]), float(quats[i, 3])
        rot = np.empty((3, 3))
        q_norm = quat_to_rotmat_into(qw, qx, qy, qz, rot)
        sc = np.empty(3)
        for j in range(3):
            sc[j] = math.exp(float(log_scales[i, j]))
        inv_z = 1.0 / tz
        rx, ry = tx * inv_z, ty * inv_z
        txz = min(max(rx, -lim_x), lim_x)
        tyz = min(max(ry, -lim_y), lim_y)
        j00, j02 = fx * inv_z, -fx * txz * inv_z
        j11, j12 = fy * inv_z, -fy * tyz * inv_z
        t0 = np.empty(3)  # rows of J W
        t1 = np.empty(3)
        for c in range(3):
            t0[c] = j00 * view[0, c] + j02 * view[2, c]
            t1[c] = j11 * view[1, c] + j12 * view[2, c]
        m = np.empty((3, 3))  # R S
        for r in range(3):
            for c in range(3):
                m[r, c] = rot[r, c] * sc[c]
        sig = np.empty((3, 3))  # Sigma = M M^T
        for r in range(3):
            for c in range(3):
                sig[r, c] = m[r, 0] * m[c, 0] + m[r, 1] * m[c, 1] + m[r, 2] * m[c, 2]
        st0 = np.empty(3)
        st1 = np.empty(3)
        for r in range(3):
            st0[r] = sig[r, 0] * t0[0] + sig[r, 1] * t0[1] + sig[r, 2] * t0[2]
            st1[r] = sig[r, 0] * t1[0] + sig[r, 1] * t1[1] + sig[r, 2] * t1[2]
        sxx = t0[0] * st0[0] + t0[1] * st0[1] + t0[2] * st0[2]
        sxy = t0[0] * st1[0] + t0[1] * st1[1] + t0[2] * st1[2]
        syy = t1[0] * st1[0] + t1[1] * st1[1] + t1[2] * st1[2]
        a, b, c_ = sxx + EPS2D, sxy, syy + EPS2D
        det = a * c_ - b * b
        idet2 = 1.0 / (det * det)

        # ---- conic (A, B, C) = (c, -b, a) / det
        ga_c, gb_c, gc_c = float(g_conics[i, 0]), float(g_conics[i, 1]), float(g_conics[i, 2])
        g_a = (-c_ * c_ * ga_c + b * c_ * gb_c - b * b * gc_c) * idet2
        g_b = (2.0 * b * c_ * ga_c - (det + 2.0 * b * b) * gb_c + 2.0 * a * b * gc_c) * idet2
        g_c = (-b * b * ga_c + a * b * gb_c - a * a * gc_c) * idet2

        # ---- opacity = sigmoid(logit) [* sqrt(det_raw / det)]
        sgm = 1.0 / (1.0 + math.exp(-float(logits[i])))
        go = float(g_opac[i])
        if antialiased:
            det_raw = sxx * syy - sxy * sxy
            ratio = det_raw / det
            comp = math.sqrt(max(ratio, AA_FLOOR))
            g_logits[i] = go * comp * sgm * (1.0 - sgm)
            if ratio > AA_FLOOR:
                g_ratio = go * sgm * 0.5 / comp
                g_raw = g_ratio / det
                g_det = -g_ratio * ratio / det
                g_a += g_det * c_ + g_raw * syy
                g_c += g_det * a + g_raw * sxx
                g_b += g_det * (-2.0 * b) - g_raw * 2.0 * sxy
        else:
            g_logits[i] = go * sgm * (1.0 - sgm)
        # g_a, g_b, g_c are now d/d(sxx, sxy, syy)

        # ---- cov2D = T Sigma T^T
        g_t0 = np.empty(3)
        g_t1 = np.empty(3)
        for c in range(3):
            g_t0[c] = 2.0 * g_a * st0[c] + g_b * st1[c]
            g_t1[c] = 2.0 * g_c * st1[c] + g_b * st0[c]
        g_sig = np.empty((3, 3))
        for r in range(3):
            for c in range(3):
                g_sig[r, c] = g_a * t0[r] * t0[c] + g_b * t0[r] * t1[c] + g_c * t1[r] * t1[c]
        g_j00 = g_t0[0] * view[0, 0] + g_t0[1] * view[0, 1] + g_t0[2] * view[0, 2]
        g_j02 = g_t0[0] * view[2, 0] + g_t0[1] * view[2, 1] + g_t0[2] * view[2, 2]
        g_j11 = g_t1[0] * view[1, 0] + g_t1[1] * view[1, 1] + g_t1[2] * view[1, 2]
        g_j12 = g_t1[0] * view[2, 0] + g_t1[1] * view[2, 1] + g_t1[2] * view[2, 2]

        # ---- view-space point: J, the projected mean and the depth
        gmx, gmy = float(g_means2d[i, 0]), float(g_means2d[i, 1])
        g_tx = gmx * fx * inv_z
        g_ty = gmy * fy * inv_z
        g_tz = float(g_depths[i]) - (gmx * fx * tx + gmy * fy * ty) * inv_z * inv_z
        g_tz -= (g_j00 * fx + g_j11 * fy) * inv_z * inv_z
        # j02 = -fx * clamp(tx / tz) / tz
        g_tz += g_j02 * fx * txz * inv_z * inv_z + g_j12 * fy * tyz * inv_z * inv_z
        if -lim_x <= rx <= lim_x:
            g_txz = -g_j02 * fx * inv_z
            g_tx += g_txz * inv_z
            g_tz -= g_txz * rx * inv_z
        if -lim_y <= ry <= lim_y:
            g_tyz = -g_j12 * fy * inv_z
            g_ty += g_tyz * inv_z
            g_tz -= g_tyz * ry * inv_z

        # ---- SH colour (gradient to sh and, through the view direction, to the mean)
        dx, dy, dz = mwx - campos[0], mwy - campos[1], mwz - campos[2]
        length = math.sqrt(dx * dx + dy * dy + dz * dz)
        ux, uy, uz = dx / length, dy / length, dz / length
        basis = np.empty(16)
        sh_basis_into(ux, uy, uz, n_coeffs, SH_CONSTANTS_F64, basis)
        bx = np.empty(16)
        by = np.empty(16)
        bz = np.empty(16)
        _sh_basis_grad(ux, uy, uz, n_coeffs, bx, by, bz)
        g_ux = g_uy = g_uz = 0.0
        for ch in range(3):
            v = 0.5
            for k in range(n_coeffs):
                v += basis[k] * sh[i, k, ch]
            if v < 0.0:  # clamped at 0
                continue
            gcol = float(g_colors[i, ch])
            for k in range(n_coeffs):
                g_sh[i, k, ch] = basis[k] * gcol
                coef = float(sh[i, k, ch]) * gcol
                g_ux += bx[k] * coef
                g_uy += by[k] * coef
                g_uz += bz[k] * coef
        proj_u = ux * g_ux + uy * g_uy + uz * g_uz
        g_means[i, 0] = (g_ux - ux * proj_u) / length
        g_means[i, 1] = (g_uy - uy * proj_u) / length
        g_means[i, 2] = (g_uz - uz * proj_u) / length
        for c in range(3):
            g_means[i, c] += view[0, c] * g_tx + view[1, c] * g_ty + view[2, c] * g_tz

        # ---- Sigma = M M^T, M = R diag(s)
        g_m = np.empty((3, 3))
        for r in range(3):
            for c in range(3):
                acc = 0.0
                for k in range(3):
                    acc += (g_sig[r, k] + g_sig[k, r]) * m[k, c]
                g_m[r, c] = acc
        g_rot = np.empty((3, 3))
        for c in range(3):
            g_s = g_m[0, c] * rot[0, c] + g_m[1, c] * rot[1, c] + g_m[2, c] * rot[2, c]
            g_scales[i, c] = g_s * sc[c]
            for r in range(3):
                g_rot[r, c] = g_m[r, c] * sc[c]

        # ---- rotation of the normalised quaternion, then the normalisation
        inv = 1.0 / max(q_norm, 1e-12)
        w, x, y, z = qw * inv, qx * inv, qy * inv, qz * inv
        g = g_rot
        gw = 2.0 * (-z * g[0, 1] + y * g[0, 2] + z * g[1, 0] - x * g[1, 2] - y * g[2, 0] + x * g[2, 1])
        gx = 2.0 * (y * g[0, 1] + z * g[0, 2] + y * g[1, 0] - 2.0 * x * g[1, 1] - w * g[1, 2]
                    + z * g[2, 0] + w * g[2, 1] - 2.0 * x * g[2, 2])
        gy = 2.0 * (-2.0 * y * g[0, 0] + x * g[0, 1] + w * g[0, 2] + x * g[1, 0] + z * g[1, 2]
                    - w * g[2, 0] + z * g[2, 1] - 2.0 * y * g[2, 2])
        gz = 2.0 * (-2.0 * z * g[0, 0] - w * g[0, 1] + x * g[0, 2] + w * g[1, 0] - 2.0 * z * g[1, 1]
                    + y * g[1, 2] + x * g[2, 0] + y * g[2, 1])
        dot = w * gw + x * gx + y * gy + z * gz
        g_quats[i, 0] = (gw - w * dot) * inv
        g_quats[i, 1] = (gx - x * dot) * inv
        g_quats[i, 2] = (gy - y * dot) * inv
        g_quats[i, 3] = (gz - z * dot) * inv
    return g_means, g_quats, g_scales, g_logits, g_sh
