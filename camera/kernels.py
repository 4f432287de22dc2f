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

__all__ = ["render_grey", "render_plane", "blob_verdict", "track_region", "TRACK_STATUS"]

#: status codes of :func:`track_region`
VALID, NO_BLOB, SEVERAL, TOO_SMALL, TOO_LARGE, ROI_BORDER, IMAGE_BORDER, NO_PIXELS = range(8)
TRACK_STATUS = ("valid", "no blob", "several candidates", "blob too small", "blob too large",
                "blob touches the ROI border", "blob touches the image border", "no marker pixels")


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
def blob_verdict(n_cand, a, bx, by, bw, bh, w, h, x0, y0, x1, y1, W, H, roi, reject_border, crit):  # pragma: no cover
    """The checks of a search (:data:`TRACK_STATUS` index): one candidate, a plausible area
    ``crit[0] <= a <= crit[1]`` [px²], its box ``(bx, by, bw, bh)`` (in the (w, h) window
    ``[x0, x1) × [y0, y1)`` of a (W, H) frame) clear of the window's inner border (``roi``)
    and of the frame's border (``reject_border``)."""
    if n_cand == 0:
        return NO_BLOB
    if n_cand > 1:
        return SEVERAL
    if a < crit[0]:
        return TOO_SMALL
    if a > crit[1]:
        return TOO_LARGE
    if roi and ((bx == 0 and x0 > 0) or (by == 0 and y0 > 0) or (bx + bw == w and x1 < W)
                or (by + bh == h and y1 < H)):
        return ROI_BORDER
    if reject_border and (bx + x0 == 0 or by + y0 == 0 or bx + bw + x0 == W or by + bh + y0 == H):
        return IMAGE_BORDER
    return VALID


@njit(cache=True, nogil=True)
def track_region(region, x0, y0, x1, y1, W, H, roi, T, bg, setup, crit, cand_areas):  # pragma: no cover
    """Threshold, 8-connected components, validity checks and grey-weighted centroid of ``region``.

    ``region`` (h, w) uint8: the searched window ``[x0, x1) × [y0, y1)`` of a
    (W, H) frame (already grey, inverted for a dark marker, median-filtered if
    asked); ``roi``: it is a search window (a blob touching its inner border is
    refused); ``T``: the threshold (marker is ``I > T``); ``bg``: the
    background estimate for the automatic weight floor (< 0: estimate it here
    as the mean of the below-threshold pixels).  ``setup`` int64:
    ``[reject_border, pad_px, speck_area_px, grey]``; ``crit`` float64:
    ``[min_area_px, max_area_px, weight_floor]`` (``weight_floor < 0``:
    automatic, ``(bg + T)/2``).

    Returns ``(status, u, v, area, n_specks, n_candidates, bg)``: ``status`` an
    index into :data:`TRACK_STATUS`, ``u, v`` the centroid in frame pixels (NaN
    unless valid) and ``bg`` the background used; ``cand_areas`` receives the
    candidates' areas for a "several candidates" message (as many as fit).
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
            if x < bx0[l]:
                bx0[l] = x
            if x > bx1[l]:
                bx1[l] = x
            if y < by0[l]:
                by0[l] = y
            if y > by1[l]:
                by1[l] = y
    chosen = 0
    n_cand = 0
    for i in range(1, nc + 1):
        if area[i] > speck:
            if n_cand < cand_areas.shape[0]:
                cand_areas[n_cand] = area[i]
            n_cand += 1
            chosen = i
    n_specks = nc - n_cand
    i = chosen
    a = area[i] if n_cand == 1 else 0
    bx, by, bw, bh = bx0[i], by0[i], bx1[i] - bx0[i] + 1, by1[i] - by0[i] + 1
    status = blob_verdict(n_cand, a, bx, by, bw, bh, w, h, x0, y0, x1, y1, W, H, roi, reject_border, crit)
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
    px0, py0 = max(bx - pad, 0), max(by - pad, 0)
    px1, py1 = min(bx + bw + pad, w), min(by + bh + pad, h)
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
