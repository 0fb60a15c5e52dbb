"""The numba passes of the 3D water view (demo/render3d.py), one function each.

Buffers are (rows, columns) float32 at the internal resolution; an empty depth texel holds
EMPTY. Camera parameters are ``OrbitCamera.params``: [eye(3), right(3), up(3), forward(3),
focal, cx, cy]. Parallel loops are gathers: every thread writes only its own rows.
"""
import math

import numba
import numpy as np

from systems.core.parallel import parallel_kernel

EMPTY = 1e30
SOLID = 1e29                    # depth below this: water


@parallel_kernel(fastmath=True)
def project(pos, vel, cam, radius, near, sx, sy, sz, sr, sv):
    """Particles → pixel centre (sx, sy), view depth sz, radius in pixels sr (0: not drawn)
    and speed sv."""
    f, cx, cy = cam[12], cam[13], cam[14]
    for i in numba.prange(pos.shape[0]):
        px = pos[i, 0] - cam[0]
        py = pos[i, 1] - cam[1]
        pz = pos[i, 2] - cam[2]
        z = px * cam[9] + py * cam[10] + pz * cam[11]
        sv[i] = math.sqrt(vel[i, 0] * vel[i, 0] + vel[i, 1] * vel[i, 1] + vel[i, 2] * vel[i, 2])
        if z <= near + radius:
            sr[i] = 0.0
            continue
        inv = f / z
        sx[i] = cx + inv * (px * cam[3] + py * cam[4] + pz * cam[5])
        sy[i] = cy - inv * (px * cam[6] + py * cam[7] + pz * cam[8])
        sz[i] = z
        sr[i] = radius * inv


@numba.njit(cache=True)
def bucket(sx, sy, sr, width, band, starts):
    """Counting sort of the drawn particles into bands of ``band`` rows (a particle goes into
    every band its disc touches): returns ``order``; band b's particles are
    order[starts[b]:starts[b + 1]]."""
    # the band range is written out in both passes: a shared inline helper returning it
    # measured 0.65 ms slower a frame at 20,000 particles (bench --render --view 3d)
    nb = starts.shape[0] - 1
    starts[:] = 0
    n = sx.shape[0]
    for i in range(n):
        r = sr[i]
        if r <= 0.0 or sx[i] + r < 0.0 or sx[i] - r > width:
            continue
        b0 = max(int(math.floor((sy[i] - r) / band)), 0)
        b1 = min(int(math.floor((sy[i] + r) / band)), nb - 1)
        for b in range(b0, b1 + 1):
            starts[b + 1] += 1
    for b in range(nb):
        starts[b + 1] += starts[b]
    order = np.empty(starts[nb], np.int64)
    fill = starts[:nb].copy()
    for i in range(n):
        r = sr[i]
        if r <= 0.0 or sx[i] + r < 0.0 or sx[i] - r > width:
            continue
        b0 = max(int(math.floor((sy[i] - r) / band)), 0)
        b1 = min(int(math.floor((sy[i] + r) / band)), nb - 1)
        for b in range(b0, b1 + 1):
            order[fill[b]] = i
            fill[b] += 1
    return order


@parallel_kernel(fastmath=True)
def splat(sx, sy, sz, sr, sv, phase, has_phase, radius, band, starts, order,
          depth, thick, speed, other, threads):
    """Each band of rows (one thread) clears its rows, then splats its particles as spheres:
    the nearest front surface into ``depth``, the chord through the sphere added into
    ``thick`` (m), chord × speed into ``speed`` and the chord of a second material's particle
    into ``other``. ``threads``: numba's thread count (bands are dealt out in turn)."""
    h, w = depth.shape
    nb = starts.shape[0] - 1
    per = (nb + threads - 1) // threads
    for k_ in numba.prange(per * threads):
        b = (k_ % per) * threads + k_ // per          # thread t takes bands t, t + T, ...
        if b >= nb:                                    # (the water is rarely spread evenly)
            continue
        y0 = b * band
        y1 = min(h, y0 + band)
        for y in range(y0, y1):
            for x in range(w):
                depth[y, x] = EMPTY
                thick[y, x] = 0.0
                speed[y, x] = 0.0
                other[y, x] = 0.0
        for k in range(starts[b], starts[b + 1]):
            i = order[k]
            cx, cy, r, z, v = sx[i], sy[i], sr[i], sz[i], sv[i]
            second = has_phase and phase[i] != 0
            ya = max(int(math.ceil(cy - r - 0.5)), y0)
            yb = min(int(math.floor(cy + r - 0.5)), y1 - 1)
            xa = max(int(math.ceil(cx - r - 0.5)), 0)
            xb = min(int(math.floor(cx + r - 0.5)), w - 1)
            inv_r2 = 1.0 / (r * r)
            for y in range(ya, yb + 1):
                dy = y + 0.5 - cy
                for x in range(xa, xb + 1):
                    dx = x + 0.5 - cx
                    q = 1.0 - (dx * dx + dy * dy) * inv_r2
                    if q > 0.0:
                        s = math.sqrt(q)
                        front = z - radius * s
                        if front < depth[y, x]:
                            depth[y, x] = front
                        chord = 2.0 * radius * s
                        thick[y, x] += chord
                        speed[y, x] += chord * v
                        if second:
                            other[y, x] += chord


@parallel_kernel(fastmath=True)
def smooth(src, dst, tsrc, tdst, vertical, reach, mu, table):
    """One 1D pass of the narrow-range filter (Truong & Yuksel 2018) on depth, along rows or
    columns: a Gaussian over ``reach``/z pixels (``table[r]``: the weights of radius r)
    whose taps behind the centre by more than ``mu`` are left out (another layer) and taps
    in front by more than ``mu`` are clamped to z − mu; empty texels are left out. The
    thickness gets the same Gaussian, without the range test."""
    h, w = src.shape
    top = table.shape[0] - 1
    wide = 8                                           # beyond 8 taps a side, every n-th tap
    flat, tflat = src.reshape(-1), tsrc.reshape(-1)
    step = w if vertical else 1
    for y in numba.prange(h):
        for x in range(w):
            z0 = src[y, x]
            if z0 >= SOLID:
                dst[y, x] = z0
                tdst[y, x] = tsrc[y, x]
                continue
            r = min(int(reach / z0 + 0.5), top)
            if r < 1:
                dst[y, x] = z0
                tdst[y, x] = tsrc[y, x]
                continue
            acc = 0.0
            wsum = 0.0
            tacc = 0.0
            twsum = 0.0
            at = y if vertical else x
            lo = max(-r, -at)
            hi = min(r, (h - 1 if vertical else w - 1) - at)
            base = y * w + x
            stride = 1
            if r > wide:
                stride = r // wide
                lo = -((-lo) // stride) * stride
            for k in range(lo, hi + 1, stride):
                z = flat[base + k * step]
                if z >= SOLID:
                    continue
                wk = table[r, abs(k)]
                tacc += wk * tflat[base + k * step]
                twsum += wk
                if z > z0 + mu:
                    continue
                zc = max(z, z0 - mu)
                acc += wk * zc
                wsum += wk
            dst[y, x] = acc / wsum
            tdst[y, x] = tacc / twsum


@numba.njit(inline="always", cache=True)
def _pick(z, za, zb):
    """The neighbour depth to difference against: the nearer in depth of the two (Green's
    rule at edges), an empty one never; returns (depth, side) with side −1 (backward),
    +1 (forward) or 0 (none)."""
    a_ok = za < SOLID
    b_ok = zb < SOLID
    if a_ok and (not b_ok or abs(za - z) <= abs(zb - z)):
        return za, -1
    if b_ok:
        return zb, 1
    return z, 0


@parallel_kernel(fastmath=True)
def shade(depth, thick, speed, raw_thick, other, cam, bg, scale, shifts, look, colour, alpha,
          normal):
    """Normals from the smoothed depth, then per texel: Fresnel reflection of a sky
    gradient, the background seen through the water (refracted, absorbed by thickness:
    Beer–Lambert) over in-scattered body colour, a specular highlight, foam. ``look``:
    [absorb rgb (1/m) ×2 materials, scatter rgb ×2, sky horizon rgb, zenith rgb, ground rgb,
    light xyz, foam_lo, foam_scale, refraction px, f0, shininess, specular, shallow rgb ×2,
    haze]. ``normal`` receives the world normal of each water texel."""
    h, w = depth.shape
    bw, bh = bg.shape
    f, cx, cy = cam[12], cam[13], cam[14]
    rx, ry, rz, ux, uy, uz = cam[3], cam[4], cam[5], cam[6], cam[7], cam[8]
    fx, fy, fz = cam[9], cam[10], cam[11]
    lx, ly, lz = look[21], look[22], look[23]
    rs, gs, bs = shifts[0], shifts[1], shifts[2]
    inv_f = 1.0 / f
    for y in numba.prange(h):
        b = (cy - (y + 0.5)) * inv_f
        for x in range(w):
            z = depth[y, x]
            if z >= SOLID:
                alpha[y, x] = 0.0
                continue
            a = (x + 0.5 - cx) * inv_f
            # view-space differences (x right, y up, z forward), the smaller side at edges
            zn, side = _pick(z, depth[y, x - 1] if x > 0 else EMPTY,
                             depth[y, x + 1] if x + 1 < w else EMPTY)
            if side == 0:
                dxx, dxy, dxz = z * inv_f, 0.0, 0.0
            else:
                an = a + side * inv_f
                s = float(side)
                dxx, dxy, dxz = s * (an * zn - a * z), s * b * (zn - z), s * (zn - z)
            zn, side = _pick(z, depth[y - 1, x] if y > 0 else EMPTY,
                             depth[y + 1, x] if y + 1 < h else EMPTY)
            if side == 0:
                dyx, dyy, dyz = 0.0, -z * inv_f, 0.0
            else:
                bn = b - side * inv_f
                s = float(side)
                dyx, dyy, dyz = s * a * (zn - z), s * (bn * zn - b * z), s * (zn - z)
            nx = dxy * dyz - dxz * dyy
            ny = dxz * dyx - dxx * dyz
            nz = dxx * dyy - dxy * dyx
            inv = 1.0 / math.sqrt(nx * nx + ny * ny + nz * nz + 1e-30)
            nx, ny, nz = nx * inv, ny * inv, nz * inv
            if nz > 0.0:                                   # face the eye
                nx, ny, nz = -nx, -ny, -nz
            wx = nx * rx + ny * ux + nz * fx               # world normal
            wy = nx * ry + ny * uy + nz * fy
            wz = nx * rz + ny * uz + nz * fz
            normal[y, x, 0] = wx
            normal[y, x, 1] = wy
            normal[y, x, 2] = wz
            vx = a * rx + b * ux + fx                      # world view ray
            vy = a * ry + b * uy + fy
            vz = a * rz + b * uz + fz
            inv = 1.0 / math.sqrt(vx * vx + vy * vy + vz * vz)
            vx, vy, vz = vx * inv, vy * inv, vz * inv
            vn = vx * wx + vy * wy + vz * wz
            cos = min(max(-vn, 0.0), 1.0)
            fres = look[27] + (1.0 - look[27]) * (1.0 - cos) ** 5
            ref_y = vy - 2.0 * vn * wy                     # reflected ray's height
            ndl = max(wx * lx + wy * ly + wz * lz, 0.0)
            hx, hy, hz = lx - vx, ly - vy, lz - vz
            inv = 1.0 / math.sqrt(hx * hx + hy * hy + hz * hz + 1e-30)
            nh = (wx * hx + wy * hy + wz * hz) * inv
            spec = look[29] * nh ** look[28] if nh > 0.97 else 0.0   # 0.97^400 < 1e-5
            t = thick[y, x]
            raw = raw_thick[y, x]
            mix2 = other[y, x] / raw if raw > 0.0 else 0.0
            mean_speed = speed[y, x] / raw if raw > 0.0 else 0.0
            foam = min(max((mean_speed - look[24]) * look[25], 0.0), 1.0)
            bend = look[26] * min(t * 4.0, 1.0)
            gx = min(max(int((x + 0.5 + nx * bend) * scale), 0), bw - 1)
            gy = min(max(int((y + 0.5 - ny * bend) * scale), 0), bh - 1)
            p = bg[gx, gy]
            for c in range(3):
                back = float((p >> (rs if c == 0 else (gs if c == 1 else bs))) & 255)
                shallow = look[30 + c] + mix2 * (look[33 + c] - look[30 + c])
                back += look[36] * (shallow - back)
                absorb = look[c] + mix2 * (look[3 + c] - look[c])
                scatter = look[6 + c] + mix2 * (look[9 + c] - look[6 + c])
                tr = math.exp(-absorb * t)
                body = back * tr + scatter * (1.0 - tr) * (0.6 + 0.4 * ndl)
                if ref_y > 0.0:
                    sky = look[12 + c] + (look[15 + c] - look[12 + c]) * math.sqrt(ref_y)
                else:
                    sky = look[12 + c] + (look[18 + c] - look[12 + c]) * min(-3.0 * ref_y, 1.0)
                v = body + fres * (sky - body) + 255.0 * spec
                v = v + foam * 0.9 * (245.0 - v)
                colour[y, x, c] = min(max(v, 0.0), 255.0)
            alpha[y, x] = 1.0


@parallel_kernel(fastmath=True)
def composite(colour, alpha, scale, pixels, shifts, amask, spans):
    """Upscale the shaded texels to the window bilinearly, weighted by coverage (premultiplied,
    so the edge fades into the background and no empty texel's colour bleeds in), and blend
    them over what the window holds. ``spans`` ((rows, 2) ints) receives each texel row's
    first and last covered column: window rows visit only those."""
    w, h = pixels.shape
    th, tw = alpha.shape
    rs, gs, bs = shifts[0], shifts[1], shifts[2]
    inv = 1.0 / scale
    for ty_ in numba.prange(th):
        first, last = tw, -1
        for tx_ in range(tw):
            if alpha[ty_, tx_] > 0.0:
                first = min(first, tx_)
                last = tx_
        spans[ty_, 0] = first
        spans[ty_, 1] = last
    for y in numba.prange(h):
        v = (y + 0.5) * inv - 0.5
        y0 = int(math.floor(v))
        ty = v - y0
        ya = min(max(y0, 0), th - 1)
        yb = min(max(y0 + 1, 0), th - 1)
        first = min(spans[ya, 0], spans[yb, 0])
        last = max(spans[ya, 1], spans[yb, 1])
        if last < first:
            continue
        x_lo = max(int((first - 0.5) * scale), 0)
        x_hi = min(int((last + 1.5) * scale) + 1, w)
        for x in range(x_lo, x_hi):
            u = (x + 0.5) * inv - 0.5
            x0 = int(math.floor(u))
            tx = u - x0
            xa = min(max(x0, 0), tw - 1)
            xb = min(max(x0 + 1, 0), tw - 1)
            a00 = alpha[ya, xa] * (1.0 - tx) * (1.0 - ty)
            a01 = alpha[ya, xb] * tx * (1.0 - ty)
            a10 = alpha[yb, xa] * (1.0 - tx) * ty
            a11 = alpha[yb, xb] * tx * ty
            a = a00 + a01 + a10 + a11
            if a <= 1e-4:
                continue
            k = 1.0 / a
            r = (a00 * colour[ya, xa, 0] + a01 * colour[ya, xb, 0]
                 + a10 * colour[yb, xa, 0] + a11 * colour[yb, xb, 0]) * k
            g = (a00 * colour[ya, xa, 1] + a01 * colour[ya, xb, 1]
                 + a10 * colour[yb, xa, 1] + a11 * colour[yb, xb, 1]) * k
            bl = (a00 * colour[ya, xa, 2] + a01 * colour[ya, xb, 2]
                  + a10 * colour[yb, xa, 2] + a11 * colour[yb, xb, 2]) * k
            if a < 0.999:
                p = pixels[x, y]
                r = r * a + ((p >> rs) & 255) * (1.0 - a)
                g = g * a + ((p >> gs) & 255) * (1.0 - a)
                bl = bl * a + ((p >> bs) & 255) * (1.0 - a)
            pixels[x, y] = ((int(r + 0.5) << rs) | (int(g + 0.5) << gs)
                            | (int(bl + 0.5) << bs) | amask)


@numba.njit(fastmath=True, cache=True)
def lines(segments, rgb, cam, depth, scale, pixels, shifts, amask, through):
    """Segments (M, 2, 3) world, in front of the near plane, as 1-pixel lines with a depth
    test against the water: where the water is nearer, the line shows through it, mixed
    ``through`` into the pixel."""
    w, h = pixels.shape
    th, tw = depth.shape
    f, cx, cy = cam[12], cam[13], cam[14]
    rs, gs, bs = shifts[0], shifts[1], shifts[2]
    for m in range(segments.shape[0]):
        ends = np.empty((2, 3))
        for e in range(2):
            px = segments[m, e, 0] - cam[0]
            py = segments[m, e, 1] - cam[1]
            pz = segments[m, e, 2] - cam[2]
            z = px * cam[9] + py * cam[10] + pz * cam[11]
            ends[e, 0] = cx + f * (px * cam[3] + py * cam[4] + pz * cam[5]) / z
            ends[e, 1] = cy - f * (px * cam[6] + py * cam[7] + pz * cam[8]) / z
            ends[e, 2] = 1.0 / z
        span = max(abs(ends[1, 0] - ends[0, 0]), abs(ends[1, 1] - ends[0, 1]))
        steps = min(int(span) + 1, 8 * (w + h))
        for s in range(steps + 1):
            t = s / steps
            x = int(ends[0, 0] + t * (ends[1, 0] - ends[0, 0]))
            y = int(ends[0, 1] + t * (ends[1, 1] - ends[0, 1]))
            if x < 0 or y < 0 or x >= w or y >= h:
                continue
            z = 1.0 / (ends[0, 2] + t * (ends[1, 2] - ends[0, 2]))
            water = depth[min(int(y / scale), th - 1), min(int(x / scale), tw - 1)]
            r, g, b = rgb[m, 0], rgb[m, 1], rgb[m, 2]
            if water < z * 0.999:
                p = pixels[x, y]
                r = through * r + (1.0 - through) * ((p >> rs) & 255)
                g = through * g + (1.0 - through) * ((p >> gs) & 255)
                b = through * b + (1.0 - through) * ((p >> bs) & 255)
            pixels[x, y] = ((int(r) << rs) | (int(g) << gs) | (int(b) << bs) | amask)
