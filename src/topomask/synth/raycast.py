"""Numba ray casting against the terrain and box objects: camera images and LiDAR returns.

Ground hits use sphere tracing on the height field: with Lipschitz bound L (max grade) a ray
o + t d cannot meet the ground before ``t + f / (L |d_xy| - d_z)`` where f is its height above
ground, so the march never tunnels through a crest; the last metres are refined by Newton steps.
Boxes are intersected with the slab test in their own frame, object by object over the pixels
(or LiDAR azimuths) their corners project to. Ground colour comes from the mip-mapped city
texture (level from the pixel footprint ``t / (f sqrt|d_z|)``), lit by the log's sun and sky.

``light`` (19,) float64: sun direction (3, city frame, unit, towards the sun), sun strength,
ambient strength, sky zenith RGB (3), sky horizon RGB (3), haze distance (m), sun RGB (3),
camera exposure, unused (2). Colours 0-1.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from .terrain import terrain_gradient, terrain_height

INF = 1e30
NEAR = 0.05  # camera near plane (m)


@numba.njit(cache=True)
def _ifloor(x):  # type: ignore[no-untyped-def]
    return int(math.floor(x))  # noqa: RUF046 (explicit int for numba typing)


@numba.njit(cache=True)
def _iceil(x):  # type: ignore[no-untyped-def]
    return int(math.ceil(x))  # noqa: RUF046


@numba.njit(cache=True)
def ground_z(waves, base, hgrid, hmeta, x, y):  # type: ignore[no-untyped-def]
    """Terrain z at (x, y): bilinear in the city's precomputed height grid (``hmeta`` = x0, y0, res;
    node (r, c) at (x0 + c res, y0 + r res)), the analytic height outside it. With >= 130 m
    wavelengths and a 2 m grid the two differ by < 1 mm."""
    px = (x - hmeta[0]) / hmeta[2]
    py = (y - hmeta[1]) / hmeta[2]
    rows, cols = hgrid.shape
    if px < 0.0 or py < 0.0 or px >= cols - 1.0 or py >= rows - 1.0:
        return terrain_height(waves, base, x, y)
    c0 = int(px)
    r0 = int(py)
    fx = px - c0
    fy = py - r0
    return ((1 - fx) * (1 - fy) * hgrid[r0, c0] + fx * (1 - fy) * hgrid[r0, c0 + 1]
            + (1 - fx) * fy * hgrid[r0 + 1, c0] + fx * fy * hgrid[r0 + 1, c0 + 1])


@numba.njit(cache=True)
def trace_ground(waves, base, lip, hgrid, hmeta, ox, oy, oz, dx, dy, dz, tmax):  # type: ignore[no-untyped-def]
    """Distance along unit ray (o, d) to the terrain, or -1 when it is not hit within ``tmax`` m."""
    dxy = math.sqrt(dx * dx + dy * dy)
    denom = lip * dxy - dz
    if denom <= 1e-9:
        return -1.0
    t = 0.0
    for _ in range(400):
        f = oz + t * dz - ground_z(waves, base, hgrid, hmeta, ox + t * dx, oy + t * dy)
        if f < 0.3:
            break
        t += f / denom
        if t > tmax:
            return -1.0
    else:
        return -1.0
    for _ in range(8):
        x = ox + t * dx
        y = oy + t * dy
        f = oz + t * dz - ground_z(waves, base, hgrid, hmeta, x, y)
        if abs(f) < 1e-3:
            break
        gx, gy = terrain_gradient(waves, x, y)
        df = dz - gx * dx - gy * dy
        if df >= -1e-9:
            t += f / denom
        else:
            t -= f / df
    if t < 0.0 or t > tmax:
        return -1.0
    return t


@numba.njit(cache=True)
def _fetch(data, off, rows, cols, r, c, ch):  # type: ignore[no-untyped-def]
    return float(data[off + (r * cols + c) * 4 + ch])


@numba.njit(cache=True)
def sample_texture(data, meta, level, lx, ly, res, base_rgba, out):  # type: ignore[no-untyped-def]
    """Trilinear RGBA (0-255) at raster-local metres (lx, ly), mip ``level`` >= 0, into ``out`` (4,)."""
    nlev = meta.shape[0]
    if level > nlev - 1:
        level = nlev - 1.0
    l0 = _ifloor(level)
    fr = level - l0
    for ch in range(4):
        out[ch] = 0.0
    for li in range(2):
        lv = l0 + li
        wl = (1.0 - fr) if li == 0 else fr
        if wl <= 0.0 or lv >= nlev:
            continue
        off, rows, cols = meta[lv, 0], meta[lv, 1], meta[lv, 2]
        scale = res * (2.0**lv)
        px = lx / scale - 0.5
        py = ly / scale - 0.5
        if px < 0.0 or py < 0.0 or px > cols - 1.0 or py > rows - 1.0:
            for ch in range(4):
                out[ch] += wl * base_rgba[ch]
            continue
        c0 = int(px)
        r0 = int(py)
        c1 = min(c0 + 1, cols - 1)
        r1 = min(r0 + 1, rows - 1)
        fx = px - c0
        fy = py - r0
        for ch in range(4):
            v = (
                (1 - fx) * (1 - fy) * _fetch(data, off, rows, cols, r0, c0, ch)
                + fx * (1 - fy) * _fetch(data, off, rows, cols, r0, c1, ch)
                + (1 - fx) * fy * _fetch(data, off, rows, cols, r1, c0, ch)
                + fx * fy * _fetch(data, off, rows, cols, r1, c1, ch)
            )
            out[ch] += wl * v


@numba.njit(cache=True)
def ray_box(obj, ox, oy, oz, dx, dy, dz):  # type: ignore[no-untyped-def]
    """Slab test of unit ray (o, d) with box ``obj`` (12,).

    Returns (t, face), face 0..5 = -x, +x, -y, +y, -z, +z in the box frame, or (-1, -1) for a miss.
    """
    c = math.cos(obj[3])
    s = math.sin(obj[3])
    rx = ox - obj[0]
    ry = oy - obj[1]
    lox = c * rx + s * ry
    loy = -s * rx + c * ry
    loz = oz - obj[2]
    ldx = c * dx + s * dy
    ldy = -s * dx + c * dy
    ldz = dz
    lo = (-obj[4], -obj[5], 0.0)
    hi = (obj[4], obj[5], obj[6])
    o = (lox, loy, loz)
    d = (ldx, ldy, ldz)
    tmin = -INF
    tmax = INF
    face = -1
    for ax in range(3):
        if abs(d[ax]) < 1e-12:
            if o[ax] < lo[ax] or o[ax] > hi[ax]:
                return -1.0, -1
            continue
        t1 = (lo[ax] - o[ax]) / d[ax]
        t2 = (hi[ax] - o[ax]) / d[ax]
        f1 = 2 * ax
        if t1 > t2:
            t1, t2 = t2, t1
            f1 = 2 * ax + 1
        if t1 > tmin:
            tmin = t1
            face = f1
        if t2 < tmax:
            tmax = t2
        if tmin > tmax:
            return -1.0, -1
    if tmin <= 1e-3:
        return -1.0, -1
    return tmin, face


@numba.njit(cache=True)
def _face_normal(obj, face):  # type: ignore[no-untyped-def]
    c = math.cos(obj[3])
    s = math.sin(obj[3])
    ax = face // 2
    sg = 1.0 if face % 2 == 1 else -1.0
    if ax == 0:
        return sg * c, sg * s, 0.0
    if ax == 1:
        return -sg * s, sg * c, 0.0
    return 0.0, 0.0, sg


@numba.njit(cache=True)
def _hash01(ix, iy, iz):  # type: ignore[no-untyped-def]
    h = (ix * 73856093) ^ (iy * 19349663) ^ (iz * 83492791)
    h = (h ^ (h >> 13)) * 1274126177
    return ((h ^ (h >> 16)) & 0xFFFF) / 65535.0


@numba.njit(cache=True)
def _object_albedo(obj, face, px, py, pz, sky_h0, sky_h1, sky_h2, out):  # type: ignore[no-untyped-def]
    """Albedo (0-1) of object ``obj`` at city point p on ``face`` into ``out`` (3,); returns reflectivity."""
    r = obj[7] / 255.0
    g = obj[8] / 255.0
    b = obj[9] / 255.0
    refl = obj[10]
    kind = int(obj[11])
    c = math.cos(obj[3])
    s = math.sin(obj[3])
    lx = c * (px - obj[0]) + s * (py - obj[1])
    ly = -s * (px - obj[0]) + c * (py - obj[1])
    lz = pz - obj[2]
    if kind == 1 and face < 4:
        u = ly if face < 2 else lx
        floor_z, bay = lz % 3.4, (u + 100.0) % 3.0
        if lz > 2.0 and 1.1 < floor_z < 2.6 and 0.8 < bay < 2.3:
            r = 0.12 + 0.35 * sky_h0
            g = 0.14 + 0.35 * sky_h1
            b = 0.18 + 0.35 * sky_h2
            refl = 0.05
    elif kind == 2:
        k = 0.7 + 0.5 * _hash01(_ifloor(px / 0.5), _ifloor(py / 0.5), _ifloor(pz / 0.5))
        r *= k
        g *= k
        b *= k
    elif kind == 3:
        r = 0.08 + 0.25 * sky_h0
        g = 0.09 + 0.25 * sky_h1
        b = 0.11 + 0.25 * sky_h2
    out[0] = r
    out[1] = g
    out[2] = b
    return refl


@numba.njit(cache=True)
def render_camera(R, origin, fx, fy, cx, cy, width, height, waves, base, lip, hgrid, hmeta,  # type: ignore[no-untyped-def]
                  tex_data, tex_meta, tex_frame, base_rgba, objects, light, tmax):
    """Render one pinhole camera. ``R`` (3, 3) camera->city, ``origin`` (3,) city metres.

    ``tex_frame`` (5,) = (ox, oy, cos a, sin a, res). Returns linear RGB (height, width, 3) float32
    in 0-1 before exposure, and depth (height, width) float32 (metres along the ray, INF = sky).
    """
    img = np.zeros((height, width, 3), np.float32)
    depth = np.full((height, width), INF, np.float32)
    hit = np.full((height, width), -2, np.int64)  # -2 sky, -1 ground, >= 0 object index
    hface = np.zeros((height, width), np.int64)
    dirs = np.zeros((height, width, 3))
    ox, oy, oz = origin[0], origin[1], origin[2]
    for v in range(height):
        for u in range(width):
            xc = (u + 0.5 - cx) / fx
            yc = (v + 0.5 - cy) / fy
            n = math.sqrt(xc * xc + yc * yc + 1.0)
            dx = (R[0, 0] * xc + R[0, 1] * yc + R[0, 2]) / n
            dy = (R[1, 0] * xc + R[1, 1] * yc + R[1, 2]) / n
            dz = (R[2, 0] * xc + R[2, 1] * yc + R[2, 2]) / n
            dirs[v, u, 0] = dx
            dirs[v, u, 1] = dy
            dirs[v, u, 2] = dz
            t = trace_ground(waves, base, lip, hgrid, hmeta, ox, oy, oz, dx, dy, dz, tmax)
            if t > 0:
                depth[v, u] = t
                hit[v, u] = -1
    corners = np.zeros((8, 3))
    for i in range(objects.shape[0]):
        ob = objects[i]
        c = math.cos(ob[3])
        s = math.sin(ob[3])
        k = 0
        for sx in (-1.0, 1.0):
            for sy in (-1.0, 1.0):
                for sz in (0.0, 1.0):
                    wx = ob[0] + c * sx * ob[4] - s * sy * ob[5] - ox
                    wy = ob[1] + s * sx * ob[4] + c * sy * ob[5] - oy
                    wz = ob[2] + sz * ob[6] - oz
                    corners[k, 0] = R[0, 0] * wx + R[1, 0] * wy + R[2, 0] * wz
                    corners[k, 1] = R[0, 1] * wx + R[1, 1] * wy + R[2, 1] * wz
                    corners[k, 2] = R[0, 2] * wx + R[1, 2] * wy + R[2, 2] * wz
                    k += 1
        # image bounding box of the box clipped to the near plane z = NEAR (corners + edge crossings)
        nfront = 0
        u0, u1, v0, v1 = 1e9, -1e9, 1e9, -1e9
        for k in range(8):
            if corners[k, 2] > NEAR:
                nfront += 1
                pu = fx * corners[k, 0] / corners[k, 2] + cx
                pv = fy * corners[k, 1] / corners[k, 2] + cy
                u0 = min(u0, pu)
                u1 = max(u1, pu)
                v0 = min(v0, pv)
                v1 = max(v1, pv)
        if nfront == 0:
            continue
        if nfront < 8:
            for k in range(8):
                for bit in (1, 2, 4):
                    j = k ^ bit
                    if j < k:
                        continue
                    za, zb = corners[k, 2], corners[j, 2]
                    if (za > NEAR) == (zb > NEAR):
                        continue
                    f = (NEAR - za) / (zb - za)
                    qx = corners[k, 0] + f * (corners[j, 0] - corners[k, 0])
                    qy = corners[k, 1] + f * (corners[j, 1] - corners[k, 1])
                    pu = fx * qx / NEAR + cx
                    pv = fy * qy / NEAR + cy
                    u0 = min(u0, pu)
                    u1 = max(u1, pu)
                    v0 = min(v0, pv)
                    v1 = max(v1, pv)
        iu0 = max(0, _ifloor(u0))
        iu1 = min(width - 1, _iceil(u1))
        iv0 = max(0, _ifloor(v0))
        iv1 = min(height - 1, _iceil(v1))
        for v in range(iv0, iv1 + 1):
            for u in range(iu0, iu1 + 1):
                t, face = ray_box(ob, ox, oy, oz, dirs[v, u, 0], dirs[v, u, 1], dirs[v, u, 2])
                if t > 0 and t < depth[v, u]:
                    depth[v, u] = t
                    hit[v, u] = i
                    hface[v, u] = face
    sun = (light[0], light[1], light[2])
    tex_ox, tex_oy, ca, sa, res = tex_frame[0], tex_frame[1], tex_frame[2], tex_frame[3], tex_frame[4]
    rgba = np.zeros(4)
    alb = np.zeros(3)
    for v in range(height):
        for u in range(width):
            dx, dy, dz = dirs[v, u, 0], dirs[v, u, 1], dirs[v, u, 2]
            e = max(dz, 0.0)
            w = math.sqrt(e)
            sky0 = light[8] * (1 - w) + light[5] * w
            sky1 = light[9] * (1 - w) + light[6] * w
            sky2 = light[10] * (1 - w) + light[7] * w
            if hit[v, u] == -2:
                glow = max(0.0, dx * sun[0] + dy * sun[1] + dz * sun[2]) ** 64
                img[v, u, 0] = sky0 + glow * light[12]
                img[v, u, 1] = sky1 + glow * light[13]
                img[v, u, 2] = sky2 + glow * light[14]
                continue
            t = depth[v, u]
            px = ox + t * dx
            py = oy + t * dy
            pz = oz + t * dz
            if hit[v, u] == -1:
                lx = ca * (px - tex_ox) + sa * (py - tex_oy)
                ly = -sa * (px - tex_ox) + ca * (py - tex_oy)
                foot = t / (fx * math.sqrt(max(abs(dz), 0.01)))
                level = max(0.0, math.log2(max(foot / res, 1e-6)))
                sample_texture(tex_data, tex_meta, level, lx, ly, res, base_rgba, rgba)
                alb[0] = rgba[0] / 255.0
                alb[1] = rgba[1] / 255.0
                alb[2] = rgba[2] / 255.0
                gx, gy = terrain_gradient(waves, px, py)
                nn = math.sqrt(gx * gx + gy * gy + 1.0)
                nx, ny, nz = -gx / nn, -gy / nn, 1.0 / nn
            else:
                ob = objects[hit[v, u]]
                _object_albedo(ob, hface[v, u], px, py, pz, light[8], light[9], light[10], alb)
                nx, ny, nz = _face_normal(ob, hface[v, u])
            lam = max(0.0, nx * sun[0] + ny * sun[1] + nz * sun[2])
            shade = light[4] + light[3] * lam
            tr = math.exp(-t / light[11])
            img[v, u, 0] = alb[0] * shade * light[12] * tr + light[8] * (1 - tr)
            img[v, u, 1] = alb[1] * shade * light[13] * tr + light[9] * (1 - tr)
            img[v, u, 2] = alb[2] * shade * light[14] * tr + light[10] * (1 - tr)
    return img, depth


@numba.njit(cache=True)
def cast_lidar(R, origin, elevations, n_az, waves, base, lip, hgrid, hmeta,  # type: ignore[no-untyped-def]
               tex_data, tex_meta, tex_frame, base_rgba, objects, tmax):
    """Cast the spinning LiDAR's beams. ``R`` (3, 3) sensor->city, ``origin`` (3,) city metres.

    Beam b at azimuth k points along (cos e cos a, cos e sin a, sin e) in the sensor frame with
    e = ``elevations[b]`` (rad) and a = -pi + 2 pi (k + 0.5) / n_az. Returns range (B, A) (-1: no
    hit), reflectivity (B, A) 0-1 and cosine of incidence (B, A).
    """
    nb = elevations.shape[0]
    rng_out = np.full((nb, n_az), -1.0)
    refl = np.zeros((nb, n_az))
    cosi = np.zeros((nb, n_az))
    ox, oy, oz = origin[0], origin[1], origin[2]
    tex_ox, tex_oy, ca, sa, res = tex_frame[0], tex_frame[1], tex_frame[2], tex_frame[3], tex_frame[4]
    rgba = np.zeros(4)
    dirs = np.zeros((nb, n_az, 3))
    for b in range(nb):
        ce = math.cos(elevations[b])
        se = math.sin(elevations[b])
        for k in range(n_az):
            a = -math.pi + 2 * math.pi * (k + 0.5) / n_az
            sx, sy, sz = ce * math.cos(a), ce * math.sin(a), se
            dx = R[0, 0] * sx + R[0, 1] * sy + R[0, 2] * sz
            dy = R[1, 0] * sx + R[1, 1] * sy + R[1, 2] * sz
            dz = R[2, 0] * sx + R[2, 1] * sy + R[2, 2] * sz
            dirs[b, k, 0] = dx
            dirs[b, k, 1] = dy
            dirs[b, k, 2] = dz
            t = trace_ground(waves, base, lip, hgrid, hmeta, ox, oy, oz, dx, dy, dz, tmax)
            if t > 0:
                px = ox + t * dx
                py = oy + t * dy
                lx = ca * (px - tex_ox) + sa * (py - tex_oy)
                ly = -sa * (px - tex_ox) + ca * (py - tex_oy)
                sample_texture(tex_data, tex_meta, 0.0, lx, ly, res, base_rgba, rgba)
                gx, gy = terrain_gradient(waves, px, py)
                nn = math.sqrt(gx * gx + gy * gy + 1.0)
                rng_out[b, k] = t
                refl[b, k] = rgba[3] / 255.0
                cosi[b, k] = abs(-gx * dx - gy * dy + dz) / nn
    emin = elevations[0]
    emax = elevations[nb - 1]
    corners = np.zeros((8, 3))
    alb = np.zeros(3)
    for i in range(objects.shape[0]):
        ob = objects[i]
        c = math.cos(ob[3])
        s = math.sin(ob[3])
        k = 0
        for qx in (-1.0, 1.0):
            for qy in (-1.0, 1.0):
                for qz in (0.0, 1.0):
                    wx = ob[0] + c * qx * ob[4] - s * qy * ob[5] - ox
                    wy = ob[1] + s * qx * ob[4] + c * qy * ob[5] - oy
                    wz = ob[2] + qz * ob[6] - oz
                    corners[k, 0] = R[0, 0] * wx + R[1, 0] * wy + R[2, 0] * wz
                    corners[k, 1] = R[0, 1] * wx + R[1, 1] * wy + R[2, 1] * wz
                    corners[k, 2] = R[0, 2] * wx + R[1, 2] * wy + R[2, 2] * wz
                    k += 1
        cxs = 0.0
        cys = 0.0
        for k in range(8):
            cxs += corners[k, 0]
            cys += corners[k, 1]
        ac = math.atan2(cys, cxs)
        lo_a, hi_a, lo_e, hi_e = 0.0, 0.0, 1e9, -1e9
        inside = math.sqrt(cxs * cxs + cys * cys) / 8.0 < math.sqrt(ob[4] ** 2 + ob[5] ** 2) + 1.0
        for k in range(8):
            rel = math.atan2(corners[k, 1], corners[k, 0]) - ac
            rel = (rel + math.pi) % (2 * math.pi) - math.pi
            lo_a = min(lo_a, rel)
            hi_a = max(hi_a, rel)
            el = math.atan2(corners[k, 2], math.sqrt(corners[k, 0] ** 2 + corners[k, 1] ** 2))
            lo_e = min(lo_e, el)
            hi_e = max(hi_e, el)
        if inside:
            k0, k1 = 0, n_az - 1
            lo_e, hi_e = emin, emax
        else:
            k0 = _ifloor((ac + lo_a + math.pi) / (2 * math.pi) * n_az - 0.5) - 1
            k1 = _iceil((ac + hi_a + math.pi) / (2 * math.pi) * n_az - 0.5) + 1
        if hi_e + 0.02 < emin or lo_e - 0.02 > emax:
            continue
        for kk in range(k0, k1 + 1):
            k = kk % n_az
            for b in range(nb):
                if elevations[b] < lo_e - 0.02 or elevations[b] > hi_e + 0.02:
                    continue
                t, face = ray_box(ob, ox, oy, oz, dirs[b, k, 0], dirs[b, k, 1], dirs[b, k, 2])
                if t > 0 and t < tmax and (rng_out[b, k] < 0 or t < rng_out[b, k]):
                    px = ox + t * dirs[b, k, 0]
                    py = oy + t * dirs[b, k, 1]
                    pz = oz + t * dirs[b, k, 2]
                    rf = _object_albedo(ob, face, px, py, pz, 0.5, 0.5, 0.5, alb)
                    nx, ny, nz = _face_normal(ob, face)
                    rng_out[b, k] = t
                    refl[b, k] = rf
                    cosi[b, k] = abs(nx * dirs[b, k, 0] + ny * dirs[b, k, 1] + nz * dirs[b, k, 2])
    return rng_out, refl, cosi
