"""Compiled (numba) pixel loops of the renderer and the tracker.

Each frame of a run is a few thousand pixels: a blurred disc, a few links and a
search window.  Written as numpy/OpenCV calls that is a few dozen small calls
per frame, whose fixed costs (≈ 1 µs each) dominate; here each job is one
compiled loop over the pixels it touches.  The arithmetic is documented in
:mod:`camera.render` and :mod:`camera.tracker`, which call these kernels.

The kernels are compiled on first use and cached next to this file
(``cache=True``); ``NUMBA_DISABLE_JIT=1`` runs them as plain Python (slow, but
handy in a debugger).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["render_grey", "render_plane", "select_blob", "track_region", "TRACK_STATUS", "CRIT_SIZE", "INFO_SIZE"]

#: status codes of :func:`track_region`
VALID, NO_BLOB, AMBIGUOUS, TOO_SMALL, TOO_LARGE, ROI_BORDER, IMAGE_BORDER, NO_PIXELS, NOT_NEAR, NOT_DISC = range(10)
TRACK_STATUS = ("valid", "no blob", "ambiguous", "blob too small", "blob too large",
                "blob touches the ROI border", "blob touches the image border", "no marker pixels",
                "no blob near the predicted position", "blob not disc-shaped")
#: ``crit`` of :func:`select_blob`: min_area_px, max_area_px, weight_floor, u_pred, v_pred, gate_px,
#: area_ref_px, max_compactness, area_ratio (the plausible band ``[ref/ratio, ref·ratio]``), ambiguity margin
CRIT_SIZE = 10
#: ``info`` of :func:`select_blob`: runner-up u, v [px]; chosen blob's binary centroid u, v [px];
#: its compactness; its cost; its distance from the prediction [px]; the number of plausible blobs
INFO_SIZE = 8



# ----------------------------------------------------------------------------- renderer
@njit(cache=True, nogil=True)
def _lo(v):  # pragma: no cover - compiled
    """First pixel index of a range starting at ``v`` [px], >= 0 (clamped before the integer cast,
    so that a far-away point cannot overflow it)."""
    return int(math.floor(min(max(v, 0.0), 1e9)))


@njit(cache=True, nogil=True)
def _hi(v, n):  # pragma: no cover - compiled
    """End (exclusive) of a pixel range ending at ``v`` [px], <= ``n``."""
    return min(int(math.ceil(min(max(v, -1.0), float(n)))) + 1, n)


@njit(cache=True, nogil=True)
def _blend(img, y, x, grey, rho, d):  # pragma: no cover - compiled
    """``I ← I + (grey − I)·c`` with the coverage ``c = clip(rho − d, 0, 1)`` (nothing when ``d >= rho``)."""
    if d < rho:
        c = rho - d
        c = 1.0 if c > 1.0 else c
        I = float(img[y, x])
        img[y, x] = int(I + (grey - I) * c + 0.5)


@njit(cache=True, nogil=True)
def _capsule(img, ax, ay, bx, by, grey, rho):  # pragma: no cover - compiled
    """The segment ``a–b`` [px] as a capsule: coverage zero at the distance ``rho`` [px] from it.

    Walks the major axis; on each of its lines only a band around the segment's line can be
    covered, ``|minor − line(major)| < rho / cos(angle to the major axis)`` (also near the caps,
    whose points are at least as far from the end point as from the line).  Beside the segment
    (``0 <= s <= 1`` along it) the distance is that to the line, ``|cross|/L``, with ``s`` and
    ``cross`` linear along the minor axis; beyond an end it is the distance to that end.
    """
    H, W = img.shape
    dx, dy = bx - ax, by - ay
    L2 = dx * dx + dy * dy
    rho2 = rho * rho
    if L2 == 0.0:   # a point: a disc
        for y in range(_lo(ay - rho), _hi(ay + rho, H)):
            for x in range(_lo(ax - rho), _hi(ax + rho, W)):
                d2 = (x - ax) ** 2 + (y - ay) ** 2
                _blend(img, y, x, grey, rho, math.sqrt(d2) if d2 < rho2 else rho)
        return
    inv_L2 = 1.0 / L2
    inv_L = math.sqrt(inv_L2)
    steep = abs(dy) > abs(dx)
    # the roles of (x, y): major coordinate m, minor coordinate n
    am, an, dm, dn = (ay, ax, dy, dx) if steep else (ax, ay, dx, dy)
    M, N = (H, W) if steep else (W, H)
    slope = dn / dm
    band = rho * math.sqrt(L2) / abs(dm) + 1e-6
    # |cross| = |(x−ax)·dy − (y−ay)·dx| = |(m−am)·dn − (n−an)·dm| in either role
    for m in range(_lo(min(am, am + dm) - rho), _hi(max(am, am + dm) + rho, M)):
        pm = m - am
        c0 = an + slope * pm
        s0 = (pm * dm - an * dn) * inv_L2   # s = ((m−am)·dm + (n−an)·dn)/L² = s0 + n·ds
        ds = dn * inv_L2
        k0 = pm * dn + an * dm              # cross/sgn = k0 − n·dm
        for n in range(_lo(c0 - band), _hi(c0 + band, N)):
            s = s0 + n * ds
            if 0.0 <= s <= 1.0:             # beside the segment: the distance to the line
                d = abs(k0 - n * dm) * inv_L
            else:                           # beyond an end: the distance to it
                e = 0.0 if s < 0.0 else 1.0
                em, en = pm - e * dm, (n - an) - e * dn
                d2 = em * em + en * en
                d = math.sqrt(d2) if d2 < rho2 else rho
            if steep:
                _blend(img, m, n, grey, rho, d)
            else:
                _blend(img, n, m, grey, rho, d)


@njit(cache=True, nogil=True)
def render_grey(img, background, segments, samples, marker_grey):  # pragma: no cover - compiled
    """Draw a frame into ``img`` (H, W) uint8, filled with ``background`` first.

    ``segments`` (n, 6): ``u0, v0, u1, v1`` [px], grey level, half-width ``w``
    [px] — drawn in order as capsules with the coverage ``c = clip(w + ½ − d,
    0, 1)``, ``d`` the pixel centre's distance to the segment (rows with a
    non-finite end point are skipped); then ``samples`` (k, 3): marker discs
    ``u, v, r`` [px], whose coverages ``clip(r + ½ − d, 0, 1)`` are averaged
    (motion blur).  Each layer is blended ``I ← I + (grey − I)·c`` and rounded
    to the nearest level.
    """
    H, W = img.shape
    img[:, :] = background
    for j in range(segments.shape[0]):
        ax, ay, bx, by = segments[j, 0], segments[j, 1], segments[j, 2], segments[j, 3]
        if math.isfinite(ax) and math.isfinite(ay) and math.isfinite(bx) and math.isfinite(by):
            _capsule(img, ax, ay, bx, by, segments[j, 4], segments[j, 5] + 0.5)
    k = samples.shape[0]
    if k == 0:
        return
    umin, umax, vmin, vmax = samples[0, 0], samples[0, 0], samples[0, 1], samples[0, 1]
    rmax = samples[0, 2]
    for i in range(1, k):
        umin = min(umin, samples[i, 0])
        umax = max(umax, samples[i, 0])
        vmin = min(vmin, samples[i, 1])
        vmax = max(vmax, samples[i, 1])
        rmax = max(rmax, samples[i, 2])
    R = rmax + 1.0
    x0, x1 = _lo(umin - R), _hi(umax + R, W)
    y0, y1 = _lo(vmin - R), _hi(vmax + R, H)
    inv_k = 1.0 / k
    for y in range(y0, y1):
        for x in range(x0, x1):
            cov = 0.0
            for i in range(k):
                ex, ey = x - samples[i, 0], y - samples[i, 1]
                c = samples[i, 2] + 0.5 - math.sqrt(ex * ex + ey * ey)
                cov += 0.0 if c < 0.0 else (1.0 if c > 1.0 else c)
            if cov > 0.0:
                I = float(img[y, x])
                img[y, x] = int(I + (marker_grey - I) * (cov * inv_k) + 0.5)


@njit(cache=True, nogil=True)
def render_plane(img, background, Hm, r_f, samples_W, links_W, link_grey, link_half_width_px, extra,
                 marker_grey, uv_out):  # pragma: no cover - compiled
    """:func:`render_grey` of plane points, projected by the homography ``Hm`` (3, 3).

    ``[U, V, Z] = Hm [x, y, 1]``, ``(u, v) = (U, V)/Z`` [px]; a marker sample
    ``samples_W`` (k, 2) [m] becomes a disc of radius ``r_f / Z`` [px]
    (``r_f`` = marker radius × focal length) and is skipped behind the camera
    (``Z <= 0``); ``links_W`` (n, 2, 2) [m] become segments of grey
    ``link_grey`` and half-width ``link_half_width_px`` (skipped when an end
    is behind the camera), followed by the pixel segments ``extra`` (m, 6).
    ``uv_out`` receives the mean image of the drawn samples (NaN if none).
    """
    k = samples_W.shape[0]
    disc = np.empty((k, 3))
    nd = 0
    for i in range(k):
        x, y = samples_W[i, 0], samples_W[i, 1]
        z = Hm[2, 0] * x + Hm[2, 1] * y + Hm[2, 2]
        if z > 0.0:
            disc[nd, 0] = (Hm[0, 0] * x + Hm[0, 1] * y + Hm[0, 2]) / z
            disc[nd, 1] = (Hm[1, 0] * x + Hm[1, 1] * y + Hm[1, 2]) / z
            disc[nd, 2] = r_f / z
            nd += 1
    n, m = links_W.shape[0], extra.shape[0]
    segs = np.empty((n + m, 6))
    for j in range(n):
        for e in range(2):
            x, y = links_W[j, e, 0], links_W[j, e, 1]
            z = Hm[2, 0] * x + Hm[2, 1] * y + Hm[2, 2]
            if z > 0.0:
                segs[j, 2 * e] = (Hm[0, 0] * x + Hm[0, 1] * y + Hm[0, 2]) / z
                segs[j, 2 * e + 1] = (Hm[1, 0] * x + Hm[1, 1] * y + Hm[1, 2]) / z
            else:
                segs[j, 2 * e] = np.nan
                segs[j, 2 * e + 1] = np.nan
        segs[j, 4] = link_grey
        segs[j, 5] = link_half_width_px
    for j in range(m):
        for c in range(6):
            segs[n + j, c] = extra[j, c]
    render_grey(img, background, segs, disc[:nd], marker_grey)
    if nd:
        su, sv = 0.0, 0.0
        for i in range(nd):
            su += disc[i, 0]
            sv += disc[i, 1]
        uv_out[0] = su / nd
        uv_out[1] = sv / nd
    else:
        uv_out[0] = np.nan
        uv_out[1] = np.nan


# ----------------------------------------------------------------------------- tracker
@njit(cache=True, nogil=True)
def _root(parent, a):  # pragma: no cover - compiled
    while parent[a] != a:
        parent[a] = parent[parent[a]]
        a = parent[a]
    return a


@njit(cache=True, nogil=True)
def _join(parent, a, b):  # pragma: no cover - compiled
    a = _root(parent, a)
    b = _root(parent, b)
    if a < b:
        parent[b] = a
        return a
    parent[a] = b
    return b


@njit(cache=True, nogil=True)
def select_blob(nc, area, bx0, by0, bx1, by1, sx, sy, sxx, syy, w, h, x0, y0, x1, y1, W, H, roi,
                reject_border, speck, crit, cand_areas, info):  # pragma: no cover - compiled
    """Choose the marker among the ``nc`` components (index 1..nc) of a searched window.

    Per component: area ``A`` [px²], bounding box ``bx0..bx1 × by0..by1`` and the coordinate sums
    ``sx, sy, sxx, syy`` (window pixels).  Components of at most ``speck`` pixels are specks and
    ignored; the others are candidates.  A candidate's binary centroid ``(ū, v̄)`` and its
    *compactness*

    .. math::  c = 2\\pi\\,(\\mu_{20} + \\mu_{02}) / A,\\qquad \\mu_{20} = \\overline{x^2} - \\bar x^2

    (1 for a disc, ``(a² + b²)/(2ab)`` for an ellipse of half-axes a, b, 1.5 for two touching discs)
    decide whether it is *plausible*: ``min_area <= A <= max_area``, ``c <= max_compactness`` and,
    with a reference area ``A_ref`` [px²], ``A_ref/ratio <= A <= A_ref·ratio`` — except that a
    candidate touching the image border (a marker partly out of view) is plausible at any
    smaller area and any shape.  With a prediction ``(u_p, v_p)`` and ``gate_px > 0`` only
    candidates within ``gate_px`` of it count (``gate_px < 0``: the prediction is a hint, no
    gate).  Cost of a plausible candidate, lowest wins:

    .. math::  J = (d/g)^2 + 2\\,|\\ln(A/A_\\mathrm{ref})| + 2\\,(c - 1)_+
              \\quad(\\text{no } A_\\mathrm{ref}:\\ -\\ln A \\text{ instead})

    with ``d`` the distance from the prediction [px] and ``g = |gate_px|`` (no term without a
    prediction).  Without a hard gate, two plausible candidates whose costs differ by less than
    the margin are *ambiguous*.  The chosen blob is then checked against the window's inner border
    (``roi``) and the image border (``reject_border``).

    Returns ``(status, chosen, n_specks, n_candidates)``; ``cand_areas`` receives the candidates'
    areas (as many as fit) and ``info`` the values listed in :data:`INFO_SIZE`.
    """
    min_a, max_a = crit[0], crit[1]
    up, vp, gate, aref = crit[3], crit[4], crit[5], crit[6]
    cmax, ratio, margin = crit[7], crit[8], crit[9]
    has_pred = not math.isnan(up)
    hard = has_pred and gate > 0.0
    g = abs(gate) if has_pred else 1.0
    best, second = 0, 0
    jb, js = math.inf, math.inf
    n_cand = 0
    n_plaus = 0
    near = 0          # the largest candidate inside the gate (for the reason when none is plausible)
    for i in range(1, nc + 1):
        a = area[i]
        if a <= speck:
            continue
        if n_cand < cand_areas.shape[0]:
            cand_areas[n_cand] = a
        n_cand += 1
        ub, vb = sx[i] / a + x0, sy[i] / a + y0
        d = 0.0
        if has_pred:
            d = math.hypot(ub - up, vb - vp)
            if hard and d > gate:
                continue
        if near == 0 or a > area[near]:
            near = i
        edge = reject_border and (bx0[i] + x0 == 0 or by0[i] + y0 == 0 or bx1[i] + 1 + x0 == W
                                  or by1[i] + 1 + y0 == H)
        mx, my = sx[i] / a, sy[i] / a
        c = 2.0 * math.pi * ((sxx[i] / a - mx * mx) + (syy[i] / a - my * my)) / a
        if a > max_a:
            continue
        if not edge:
            if a < min_a or c > cmax:
                continue
            if aref > 0.0 and (a < aref / ratio or a > aref * ratio):
                continue
        elif aref > 0.0 and a > aref * ratio:
            continue
        n_plaus += 1
        J = (d / g) ** 2 if has_pred else 0.0
        J += 2.0 * abs(math.log(a / aref)) if aref > 0.0 else -math.log(a)
        if not edge and c > 1.0:
            J += 2.0 * (c - 1.0)
        if J < jb:
            second, js = best, jb
            best, jb = i, J
        elif J < js:
            second, js = i, J
    n_specks = nc - n_cand
    for k in range(INFO_SIZE):
        info[k] = np.nan
    info[7] = n_plaus
    if n_cand == 0:
        return NO_BLOB, 0, n_specks, n_cand
    if best == 0:
        if near == 0:
            return NOT_NEAR, 0, n_specks, n_cand
        i = near
        a = area[i]
        info[2], info[3] = sx[i] / a + x0, sy[i] / a + y0
        mx, my = sx[i] / a, sy[i] / a
        info[4] = 2.0 * math.pi * ((sxx[i] / a - mx * mx) + (syy[i] / a - my * my)) / a
        if a > max_a or (aref > 0.0 and a > aref * ratio):
            return TOO_LARGE, i, n_specks, n_cand
        if a < min_a or (aref > 0.0 and a < aref / ratio):
            return TOO_SMALL, i, n_specks, n_cand
        return NOT_DISC, i, n_specks, n_cand
    i = best
    a = area[i]
    info[2], info[3] = sx[i] / a + x0, sy[i] / a + y0
    mx, my = sx[i] / a, sy[i] / a
    info[4] = 2.0 * math.pi * ((sxx[i] / a - mx * mx) + (syy[i] / a - my * my)) / a
    info[5] = jb
    if has_pred:
        info[6] = math.hypot(info[2] - up, info[3] - vp)
    if second != 0:
        info[0], info[1] = sx[second] / area[second] + x0, sy[second] / area[second] + y0
        if not hard and js - jb < margin:
            return AMBIGUOUS, i, n_specks, n_cand
    if roi and ((bx0[i] == 0 and x0 > 0) or (by0[i] == 0 and y0 > 0) or (bx1[i] + 1 == w and x1 < W)
                or (by1[i] + 1 == h and y1 < H)):
        return ROI_BORDER, i, n_specks, n_cand
    if reject_border and (bx0[i] + x0 == 0 or by0[i] + y0 == 0 or bx1[i] + 1 + x0 == W or by1[i] + 1 + y0 == H):
        return IMAGE_BORDER, i, n_specks, n_cand
    return VALID, i, n_specks, n_cand


@njit(cache=True, nogil=True)
def track_region(region, x0, y0, x1, y1, W, H, roi, T, bg, setup, crit, cand_areas, info):  # pragma: no cover
    """Threshold, 8-connected components, marker selection and grey-weighted centroid of ``region``.

    ``region`` (h, w) uint8: the searched window ``[x0, x1) × [y0, y1)`` of a
    (W, H) frame (already grey, inverted for a dark marker, background-subtracted
    or median-filtered as asked); ``roi``: it is a search window (a chosen blob
    touching its inner border is refused); ``T``: the threshold (marker is
    ``I > T``); ``bg``: the background estimate for the automatic weight floor
    (< 0: estimate it here as the mean of the below-threshold pixels).
    ``setup`` int64: ``[reject_border, pad_px, speck_area_px, grey]``;
    ``crit`` float64 (:data:`CRIT_SIZE`): ``[min_area_px, max_area_px,
    weight_floor, ...]`` and the selection's prediction, gate and reference
    (:func:`select_blob`; ``weight_floor < 0``: automatic, ``(bg + T)/2``).

    Returns ``(status, u, v, area, n_specks, n_candidates, bg)``: ``status`` an
    index into :data:`TRACK_STATUS`, ``u, v`` the grey centroid in frame pixels
    (NaN unless valid), ``area`` the chosen (or reported) blob's area and ``bg``
    the background used; ``cand_areas`` and ``info`` as in :func:`select_blob`.
    The centroid weights ``w = max(I − f, 0)`` cover the chosen blob's bounding box
    padded by ``pad_px``, other components excluded.
    """
    reject_border, pad, speck, grey = setup[0], setup[1], setup[2], setup[3]
    h, w = region.shape
    nan = np.nan
    lab = np.zeros((h, w), np.int32)
    parent = np.empty(h * w // 2 + 2, np.int32)
    n = 0
    for y in range(h):
        for x in range(w):
            if region[y, x] <= T:
                continue
            m = 0
            if y > 0:
                for xx in range(max(x - 1, 0), min(x + 2, w)):
                    l = lab[y - 1, xx]
                    if l:
                        m = l if m == 0 else _join(parent, m, l)
            if x > 0:
                l = lab[y, x - 1]
                if l:
                    m = l if m == 0 else _join(parent, m, l)
            if m == 0:
                n += 1
                parent[n] = n
                m = n
            lab[y, x] = m
    # compact the roots; per component: area, bounding box, coordinate sums
    final = np.zeros(n + 1, np.int32)
    nc = 0
    for i in range(1, n + 1):
        r = _root(parent, i)
        if r == i:
            nc += 1
            final[i] = nc
    for i in range(1, n + 1):
        final[i] = final[_root(parent, i)]
    area = np.zeros(nc + 1, np.int64)
    bx0 = np.full(nc + 1, w, np.int64)
    by0 = np.full(nc + 1, h, np.int64)
    bx1 = np.full(nc + 1, -1, np.int64)
    by1 = np.full(nc + 1, -1, np.int64)
    sx = np.zeros(nc + 1, np.float64)
    sy = np.zeros(nc + 1, np.float64)
    sxx = np.zeros(nc + 1, np.float64)
    syy = np.zeros(nc + 1, np.float64)
    bg_sum = 0.0
    bg_n = 0
    for y in range(h):
        for x in range(w):
            l = lab[y, x]
            if l == 0:
                bg_sum += region[y, x]
                bg_n += 1
                continue
            l = final[l]
            lab[y, x] = l
            area[l] += 1
            sx[l] += x
            sy[l] += y
            sxx[l] += x * x
            syy[l] += y * y
            if x < bx0[l]:
                bx0[l] = x
            if x > bx1[l]:
                bx1[l] = x
            if y < by0[l]:
                by0[l] = y
            if y > by1[l]:
                by1[l] = y
    status, i, n_specks, n_cand = select_blob(nc, area, bx0, by0, bx1, by1, sx, sy, sxx, syy, w, h, x0, y0,
                                              x1, y1, W, H, roi, reject_border, speck, crit, cand_areas, info)
    a = area[i] if i > 0 else 0
    if status != VALID:
        return status, nan, nan, a, n_specks, n_cand, bg
    if not grey:
        return VALID, sx[i] / a + x0, sy[i] / a + y0, a, n_specks, n_cand, bg
    floor = crit[2]
    if floor < 0.0:
        if bg < 0.0:
            bg = bg_sum / bg_n if bg_n else 0.0
        floor = 0.5 * (bg + T)
    f = int(min(max(np.rint(floor), 0.0), 255.0))
    bx, by = bx0[i], by0[i]
    px0, py0 = max(bx - pad, 0), max(by - pad, 0)
    px1, py1 = min(bx1[i] + 1 + pad, w), min(by1[i] + 1 + pad, h)
    m00 = 0.0
    m10 = 0.0
    m01 = 0.0
    for y in range(py0, py1):
        for x in range(px0, px1):
            l = lab[y, x]
            if l != 0 and l != i:
                continue
            wt = int(region[y, x]) - f
            if wt > 0:
                m00 += wt
                m10 += (x - px0) * wt
                m01 += (y - py0) * wt
    if m00 <= 0.0:
        return NO_PIXELS, nan, nan, a, n_specks, n_cand, bg
    return VALID, (m10 / m00 + px0) + x0, (m01 / m00 + py0) + y0, a, n_specks, n_cand, bg


@njit(cache=True, nogil=True)
def _median(buf, n):  # pragma: no cover - compiled
    """Median of ``buf[:n]`` (sorted in place: insertion sort, n is a window's side)."""
    for i in range(1, n):
        v = buf[i]
        j = i - 1
        while j >= 0 and buf[j] > v:
            buf[j + 1] = buf[j]
            j -= 1
        buf[j + 1] = v
    return 0.5 * (buf[(n - 1) // 2] + buf[n // 2])


@njit(cache=True, nogil=True)
def subtract_plane_background(region, out, scratch):  # pragma: no cover - compiled
    """``out = max(region − B, 0)`` (rounded) for the plane ``B(x, y) = b0 + bx·(x − xc) + by·(y − yc)``
    through the medians of the window's four sides [grey levels].

    The search window around a tracked marker has background on its sides (a marker touching a
    side is refused anyway), and over a few tens of pixels uneven light is close to a plane:
    ``bx = (m_right − m_left)/(w − 1)``, ``by = (m_bottom − m_top)/(h − 1)``, ``b0`` the mean of the
    four medians, ``(xc, yc)`` the window's centre.  A median ignores a glint or a link crossing a
    side.  ``scratch``: float64 of at least ``max(h, w)`` elements.  Returns ``b0`` (the background
    at the centre).
    """
    h, w = region.shape
    for x in range(w):
        scratch[x] = region[0, x]
    mt = _median(scratch, w)
    for x in range(w):
        scratch[x] = region[h - 1, x]
    mb = _median(scratch, w)
    for y in range(h):
        scratch[y] = region[y, 0]
    ml = _median(scratch, h)
    for y in range(h):
        scratch[y] = region[y, w - 1]
    mr = _median(scratch, h)
    bx = (mr - ml) / (w - 1) if w > 1 else 0.0
    by = (mb - mt) / (h - 1) if h > 1 else 0.0
    b0 = 0.25 * (mt + mb + ml + mr)
    xc, yc = 0.5 * (w - 1), 0.5 * (h - 1)
    for y in range(h):
        row = b0 + by * (y - yc) - bx * xc
        for x in range(w):
            d = float(region[y, x]) - (row + bx * x)
            out[y, x] = 0 if d <= 0.0 else (255 if d >= 255.0 else int(d + 0.5))
    return b0
