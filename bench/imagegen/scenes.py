#!/usr/bin/env python3
"""Independent scene generator for object localization (numpy + OpenCV; photographs from scikit-image).

Shares no code with servograsp's renderer (`sim::render`) nor with its test-scene renderers: polyhedral
objects read from model JSON files (`{"vertices": [[x,y,z],...], "faces": [[i,j,k,...],...]}`, metres, faces
counter-clockwise seen from outside) are ray-cast per pixel (8x8 point samples per pixel, an exact point-in-polygon test at each) with a z-buffer, on a
table textured with a real photograph, with

* flat or photo-textured faces, Lambertian shading from one directional light plus ambient, faces whose gray
  level may be close to the table's local gray (low contrast), Phong specular highlights;
* the object's shadow cast on the table, distractor boxes and flat clutter (disks, polygons, photo patches);
* Gaussian blur, vignetting, sensor noise, lens distortion (OpenCV's k1, k2, p1, p2, k3), JPEG compression;
* objects 40-300 px across, at 640x480, 1280x960 or 1920x1080.

Each scene writes `NAME.jpg` (8-bit gray), `NAME.guess.json` (the rough camera guess in the format of
`servograsp locate --camera-guess`: pose rotated by `--rot-deg` about a random axis and moved `--trans-m` in a
random direction, focal length off by +-`--focal-error`, principal point at the image centre) and
`NAME.truth.json`: the true intrinsics (with distortion), `camera_T_object`, the pinhole camera matrix
`K [R | t]`, every vertex's pixel as seen (distorted) and through the pinhole, and whether it is visible.

    python3 bench/imagegen/scenes.py --out /tmp/scenes --count 40 --res 640x480 --seed 1 [--set dev|heldout]

The `dev` and `heldout` sets use disjoint photographs (tables and face textures) and disjoint seeds: tune
on `dev` only, report `heldout` separately.
"""

import argparse
import functools
import json
import math
import os
import sys

import cv2
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
MODELS = os.path.normpath(os.path.join(HERE, "..", "..", "crates", "vision", "tests", "data", "locate", "models"))
BUILTINS = ["box", "l-block", "house", "wedge", "u-block"]
SS = 8  # samples per pixel along each axis inside the object's bounding box

PHOTOS = {
    "dev": {"table": ["brick", "grass", "gravel", "camera", "coffee", "chelsea", "page"],
            "face": ["brick", "gravel", "text", "grass"]},
    "heldout": {"table": ["astronaut", "rocket", "moon", "coins", "clock", "cat", "hubble_deep_field"],
                "face": ["page", "camera", "cell", "moon"]},
}


@functools.lru_cache(maxsize=None)
def photo(name):
    """A scikit-image bundled photograph as float gray in [0, 255] (do not modify the returned array)."""
    import skimage.data
    im = getattr(skimage.data, name)()
    if im.ndim == 3:
        im = cv2.cvtColor(im[..., :3], cv2.COLOR_RGB2GRAY)
    return im.astype(np.float32)


def load_model(name):
    with open(os.path.join(MODELS, name + ".json")) as f:
        m = json.load(f)
    return np.array(m["vertices"], float), [list(f) for f in m["faces"]]


def rot_axis_angle(axis, angle):
    r, _ = cv2.Rodrigues(np.asarray(axis, float).reshape(3, 1) / np.linalg.norm(axis) * angle)
    return r


def random_unit(rng):
    while True:
        v = rng.uniform(-1, 1, 3)
        n = np.linalg.norm(v)
        if 0.1 < n <= 1:
            return v / n


def look_at(eye, target):
    """camera_T_world (R, t) for a camera at `eye` looking at `target`, image y pointing down the world's z."""
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    if np.linalg.norm(x) < 1e-6:
        x = np.array([1.0, 0.0, 0.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    r = np.stack([x, y, z])
    return r, -r @ eye


class Solid:
    """Faces of one polyhedron in the world frame, with per-face appearance."""

    def __init__(self, verts_w, faces, owner):
        self.v = verts_w
        self.faces = faces
        self.owner = owner
        self.normals = []
        for f in faces:
            p = verts_w[f]
            n = np.zeros(3)
            for i in range(len(f)):  # Newell's normal: robust for non-convex planar faces
                a, b = p[i], p[(i + 1) % len(f)]
                n += np.cross(a, b)
            self.normals.append(n / np.linalg.norm(n))


def faces_of_box(rng, centre, size, yaw):
    sx, sy, sz = size
    c = np.array([[x, y, z] for z in (0, sz) for y in (-sy / 2, sy / 2) for x in (-sx / 2, sx / 2)])
    r = rot_axis_angle([0, 0, 1], yaw)
    v = c @ r.T + np.array([centre[0], centre[1], 0.0])
    faces = [[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]]
    return v, faces


class Scene:
    def __init__(self, rng, w, h, model_name, args, photos):
        self.rng, self.w, self.h, self.args = rng, w, h, args
        self.model_name = model_name
        self.photos = photos
        self.vo, self.faces = load_model(model_name)
        self.setup_camera()
        self.setup_world()

    def setup_camera(self):
        rng, w, h = self.rng, self.w, self.h
        f = w * rng.uniform(0.9, 1.6)
        self.k = np.array([[f, 0, (w - 1) / 2 + rng.uniform(-0.03, 0.03) * w],
                           [0, f * rng.uniform(0.998, 1.002), (h - 1) / 2 + rng.uniform(-0.03, 0.03) * h],
                           [0, 0, 1.0]])
        if self.args.distortion:
            k1 = rng.uniform(-0.25, 0.12)
            self.dist = np.array([k1, rng.uniform(-0.05, 0.1) * abs(k1) * 4, rng.uniform(-2e-3, 2e-3),
                                  rng.uniform(-2e-3, 2e-3), 0.0])
        else:
            self.dist = np.zeros(5)
        extent = np.max(np.linalg.norm(self.vo - self.vo.mean(0), axis=1)) * 2
        size_px = math.exp(rng.uniform(math.log(self.args.min_px), math.log(self.args.max_px)))
        self.distance = max(f * extent / size_px, 4 * extent)
        self.size_px = f * extent / self.distance

    def setup_world(self):
        rng = self.rng
        yaw = rng.uniform(0, 2 * math.pi)
        self.world_R_object = rot_axis_angle([0, 0, 1], yaw)
        self.world_t_object = np.zeros(3)
        vw = self.vo @ self.world_R_object.T + self.world_t_object
        self.solids = [Solid(vw, self.faces, 0)]
        elevation = math.radians(rng.uniform(25, 75))
        azimuth = rng.uniform(0, 2 * math.pi)
        centre = vw.mean(0)
        eye = centre + self.distance * np.array(
            [math.cos(elevation) * math.cos(azimuth), math.cos(elevation) * math.sin(azimuth), math.sin(elevation)])
        # Aim off the object so that it is not always at the image centre.
        half = 0.3 * self.distance * min(self.w, self.h) / self.k[0, 0]
        target = centre + np.array([rng.uniform(-half, half), rng.uniform(-half, half), 0.0])
        self.camera_R_world, self.camera_t_world = look_at(eye, target)
        self.light = random_unit(rng)
        self.light[2] = abs(self.light[2]) + 0.5
        self.light /= np.linalg.norm(self.light)
        self.add_distractors(vw, extent=np.ptp(vw, axis=0).max())

    def add_distractors(self, vw, extent):
        rng = self.rng
        for i in range(rng.integers(0, self.args.distractors + 1)):
            ang = rng.uniform(0, 2 * math.pi)
            rad = extent * rng.uniform(1.3, 3.0)
            c = vw.mean(0)[:2] + rad * np.array([math.cos(ang), math.sin(ang)])
            size = extent * rng.uniform(0.3, 0.9, 3)
            v, faces = faces_of_box(rng, c, size, rng.uniform(0, math.pi))
            self.solids.append(Solid(v, faces, i + 1))

    # ---- projection -------------------------------------------------------------------------------
    def to_camera(self, pw):
        return pw @ self.camera_R_world.T + self.camera_t_world

    def pinhole(self, pc):
        p = pc @ self.k.T
        return p[:, :2] / p[:, 2:3]

    def distorted(self, pc):
        rvec = np.zeros(3)
        px, _ = cv2.projectPoints(pc.reshape(-1, 1, 3), rvec, np.zeros(3), self.k, self.dist)
        return px.reshape(-1, 2)

    # ---- the table -------------------------------------------------------------------------------
    def table_image(self):
        rng, w, h = self.rng, self.w, self.h
        tex = photo(self.photos["table"][rng.integers(len(self.photos["table"]))])
        tex = cv2.GaussianBlur(tex, (0, 0), 0.7)
        gain, offset = rng.uniform(0.4, 1.0), rng.uniform(20, 120)
        tex = np.clip((tex - tex.mean()) * gain + tex.mean() * 0.5 + offset, 0, 255)
        metres = self.distance * rng.uniform(0.4, 1.5)  # the photograph covers this many metres of table
        uu, vv = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
        rays = np.stack([uu, vv, np.ones_like(uu)], -1) @ np.linalg.inv(self.k).T
        rays_w = rays @ self.camera_R_world  # R^T d for each ray
        eye = -self.camera_R_world.T @ self.camera_t_world
        t = -eye[2] / np.where(np.abs(rays_w[..., 2]) < 1e-9, -1e-9, rays_w[..., 2])
        x = eye[0] + t * rays_w[..., 0]
        y = eye[1] + t * rays_w[..., 1]
        s = tex.shape[1] / metres
        mapx = mirror(x * s, tex.shape[1] - 1).astype(np.float32)
        mapy = mirror(y * s, tex.shape[0] - 1).astype(np.float32)
        img = cv2.remap(tex, mapx, mapy, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
        img[t <= 0] = rng.uniform(40, 200)  # above the horizon: a plain wall
        return img, (x, y, t > 0)

    def flat_clutter(self, img, table_xy):
        rng = self.rng
        x, y, ok = table_xy
        c = self.solids[0].v.mean(0)
        extent = np.ptp(self.solids[0].v, axis=0).max()
        for _ in range(rng.integers(0, self.args.clutter + 1)):
            ang, rad = rng.uniform(0, 2 * math.pi), extent * rng.uniform(0.9, 4.0)
            cx, cy = c[0] + rad * math.cos(ang), c[1] + rad * math.sin(ang)
            r = extent * rng.uniform(0.1, 0.6)
            if rng.uniform() < 0.5:
                mask = (x - cx) ** 2 + (y - cy) ** 2 < r * r
            else:
                a = rng.uniform(0, math.pi)
                lx = (x - cx) * math.cos(a) + (y - cy) * math.sin(a)
                ly = -(x - cx) * math.sin(a) + (y - cy) * math.cos(a)
                mask = (np.abs(lx) < r) & (np.abs(ly) < r * rng.uniform(0.1, 1.0))
            img[mask & ok] = rng.uniform(20, 235)
        return img

    def shadow(self, img):
        """Darkens the table where the object's faces, projected along the light onto z = 0, fall."""
        mask = np.zeros((self.h, self.w), np.uint8)
        for s in self.solids:
            proj = s.v - np.outer(s.v[:, 2] / self.light[2], self.light)
            for f in s.faces:
                pc = self.to_camera(proj[f])
                if np.any(pc[:, 2] <= 1e-3):
                    continue
                px = self.pinhole(pc)
                cv2.fillPoly(mask, [np.round(px * 16).astype(np.int32)], 255, cv2.LINE_AA, shift=4)
        soft = cv2.GaussianBlur(mask.astype(np.float32) / 255, (0, 0), max(0.8, 0.004 * self.size_px * 3))
        return img * (1 - self.rng.uniform(0.25, 0.55) * soft)

    # ---- the objects -------------------------------------------------------------------------------
    def face_appearance(self, table_mean):
        """Albedo (gray levels), texture or None, specular strength, per face of every solid. Low-contrast
        objects give about half of their faces the shaded gray of the table around the object."""
        rng = self.rng
        out = []
        base = rng.uniform(60, 230)
        low = rng.uniform() < self.args.low_contrast
        for s in self.solids:
            faces = []
            for fi in range(len(s.faces)):
                if s.owner == 0:
                    alb = base * rng.uniform(0.85, 1.15)
                    if low and rng.uniform() < 0.5:
                        lit = 0.3 + 0.7 * max(0.0, float(s.normals[fi] @ self.light))
                        alb = table_mean * rng.uniform(0.92, 1.08) / lit
                else:
                    alb = rng.uniform(40, 240)
                tex = None
                if rng.uniform() < self.args.textured:
                    tex = (photo(self.photos["face"][rng.integers(len(self.photos["face"]))]),
                           rng.uniform(0.15, 0.5), rng.uniform(0.3, 1.0))
                faces.append((alb, tex, rng.uniform(0, 0.6) if s.owner == 0 else 0.2))
            out.append(faces)
        return out

    def render_objects(self, img):
        """Ray-casts every solid (SS x SS samples per pixel) and composites it over `img`."""
        pts = np.concatenate([self.to_camera(s.v) for s in self.solids])
        if np.any(pts[:, 2] <= 1e-3):
            raise ValueError("a solid behind the camera")
        px = self.pinhole(pts)
        u0, v0 = np.clip(np.floor(px.min(0)) - 2, 0, [self.w - 1, self.h - 1]).astype(int)
        u1, v1 = np.clip(np.ceil(px.max(0)) + 2, 0, [self.w - 1, self.h - 1]).astype(int)
        own = self.pinhole(self.to_camera(self.solids[0].v))
        a0 = np.clip(np.floor(own.min(0)), 0, [self.w - 1, self.h - 1]).astype(int)
        a1 = np.clip(np.ceil(own.max(0)), 0, [self.w - 1, self.h - 1]).astype(int)
        table_mean = float(np.median(img[a0[1]:a1[1] + 1, a0[0]:a1[0] + 1]))
        app = self.face_appearance(table_mean)
        bw, bh = (u1 - u0 + 1) * SS, (v1 - v0 + 1) * SS
        us = u0 - 0.5 + (np.arange(bw) + 0.5) / SS
        vs = v0 - 0.5 + (np.arange(bh) + 0.5) / SS
        uu, vv = np.meshgrid(us, vs)
        rays = np.stack([uu, vv, np.ones_like(uu)], -1) @ np.linalg.inv(self.k).T
        zbuf = np.full((bh, bw), np.inf)
        shade = np.zeros((bh, bw))
        ids = np.full((bh, bw), -1)
        light_c = self.camera_R_world @ self.light
        nface = 0
        for s, sa in zip(self.solids, app):
            vc = self.to_camera(s.v)
            for fi, f in enumerate(s.faces):
                n = self.camera_R_world @ s.normals[fi]
                c = n @ vc[f[0]]
                if c >= 0:  # back face (the camera centre is behind its plane)
                    nface += 1
                    continue
                q = (self.pinhole(vc[f]) - [u0 - 0.5, v0 - 0.5]) * SS - 0.5
                sel = polygon_samples(q, bh, bw)
                denom = rays[sel] @ n
                t = c / np.where(np.abs(denom) < 1e-12, 1e-12, denom)
                closer = (t > 0) & (t < zbuf[sel])
                idx = np.flatnonzero(sel.ravel())[closer]
                zbuf.ravel()[idx] = t[closer]
                ids.ravel()[idx] = nface
                p3 = rays.reshape(-1, 3)[idx] * t[closer, None]
                shade.ravel()[idx] = self.face_shade(p3, n, light_c, sa[fi], s.v[f], vc[f])
                nface += 1
        cov = (ids >= 0).astype(np.float32)
        obj = cv2.resize(shade.astype(np.float32), (u1 - u0 + 1, v1 - v0 + 1), interpolation=cv2.INTER_AREA)
        alpha = cv2.resize(cov, (u1 - u0 + 1, v1 - v0 + 1), interpolation=cv2.INTER_AREA)
        sub = img[v0:v1 + 1, u0:u1 + 1]
        img[v0:v1 + 1, u0:u1 + 1] = sub * (1 - alpha) + obj
        self.zbuf, self.box = zbuf, (u0, v0)
        return img

    def face_shade(self, p3, n, light_c, appearance, vw, vc):
        alb, tex, spec = appearance
        diffuse = max(0.0, float(n @ light_c))
        g = np.full(len(p3), alb * (0.3 + 0.7 * diffuse))
        if tex is not None:
            im, contrast, scale = tex
            e1 = vc[1] - vc[0]
            e1 /= np.linalg.norm(e1)
            e2 = np.cross(n, e1)
            d = p3 - vc[0]
            s = im.shape[1] / (scale * max(np.ptp(vc, axis=0).max(), 1e-3) * 3)
            a = mirror(d @ e1 * s, im.shape[1] - 1).astype(int)
            b = mirror(d @ e2 * s, im.shape[0] - 1).astype(int)
            t = im[b, a] / 255.0 - 0.5
            g = g * (1 + 2 * contrast * t)
        if spec > 0:
            view = -p3 / np.linalg.norm(p3, axis=1, keepdims=True)
            refl = 2 * (n @ light_c) * n - light_c
            g = g + 255 * spec * np.clip(view @ refl, 0, 1) ** 40
        return g

    # ---- camera effects --------------------------------------------------------------------------
    def camera_effects(self, img):
        rng, w, h = self.rng, self.w, self.h
        if np.any(self.dist != 0):
            uu, vv = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))
            pts = np.stack([uu.ravel(), vv.ravel()], -1).reshape(-1, 1, 2)
            und = cv2.undistortPoints(pts, self.k, self.dist, None, None, self.k,
                                      (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 40, 1e-6))
            und = und.reshape(h, w, 2).astype(np.float32)
            img = cv2.remap(img, und[..., 0], und[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
        blur = rng.uniform(0.0, self.args.blur) * max(1.0, w / 640)
        if blur > 0.2:
            img = cv2.GaussianBlur(img, (0, 0), blur)
        uu, vv = np.meshgrid((np.arange(w) - w / 2) / (w / 2), (np.arange(h) - h / 2) / (w / 2))
        img = img * (1 - rng.uniform(0, 0.35) * (uu ** 2 + vv ** 2))
        img = img + rng.normal(0, rng.uniform(1, self.args.noise), img.shape)
        q = int(rng.integers(self.args.jpeg_min, 96))
        ok, buf = cv2.imencode(".jpg", np.clip(img, 0, 255).astype(np.uint8), [cv2.IMWRITE_JPEG_QUALITY, q])
        return buf, q, blur

    # ---- truth and guess --------------------------------------------------------------------------
    def vertex_truth(self):
        camera_R_object = self.camera_R_world @ self.world_R_object
        camera_t_object = self.camera_R_world @ self.world_t_object + self.camera_t_world
        vc = self.vo @ camera_R_object.T + camera_t_object
        pin = self.pinhole(vc)
        seen = self.distorted(vc)
        visible = []
        u0, v0 = self.box
        for p, z in zip(pin, vc[:, 2]):
            i, j = int((p[1] - v0 + 0.5) * SS), int((p[0] - u0 + 0.5) * SS)
            win = self.zbuf[max(i - 2, 0):i + 3, max(j - 2, 0):j + 3]
            inside = 0 <= p[0] <= self.w - 1 and 0 <= p[1] <= self.h - 1
            # Along a ray the z-buffer holds the distance parameter t (z = t for rays with unit z).
            visible.append(bool(inside and win.size and np.min(win) >= z * (1 - 2e-3)))
        return camera_R_object, camera_t_object, pin, seen, visible

    def guess(self, camera_R_object, camera_t_object):
        rng, a = self.rng, self.args
        dr = rot_axis_angle(random_unit(rng), math.radians(a.rot_deg))
        # Turn about the object's centre: the guess's error does not grow with the distance.
        c = self.vo.mean(0)
        r_g = camera_R_object @ dr
        t_g = camera_R_object @ c + camera_t_object - r_g @ c + a.trans_m * random_unit(rng)
        f = self.k[0, 0] * (1 + a.focal_error * rng.choice([-1.0, 1.0]))
        intr = {"fx": f, "fy": f, "cx": (self.w - 1) / 2, "cy": (self.h - 1) / 2}
        if a.distortion and a.guess_distortion:
            intr["distortion"] = dict(zip(["k1", "k2", "p1", "p2", "k3"], map(float, self.dist)))
        return {"intrinsics": intr, "camera_T_object": homogeneous(r_g, t_g)}


def polygon_samples(q, bh, bw):
    """The samples of a `bh x bw` grid (sample (i, j) at point (j, i)) inside polygon `q` (x, y rows), by
    the crossing-number test at each sample's point: exact point sampling, no dilation of the outline (a
    rasterizer's polygon fill also takes in the samples its outline passes near)."""
    mask = np.zeros((bh, bw), bool)
    lo = np.clip(np.floor(q.min(0)).astype(int), 0, [bw - 1, bh - 1])
    hi = np.clip(np.ceil(q.max(0)).astype(int), 0, [bw - 1, bh - 1])
    xs = np.arange(lo[0], hi[0] + 1, dtype=np.float64)
    ys = np.arange(lo[1], hi[1] + 1, dtype=np.float64)[:, None]
    inside = np.zeros((len(ys), len(xs)), bool)
    for k in range(len(q)):
        (ax, ay), (bx, by) = q[k], q[(k + 1) % len(q)]
        if ay == by:
            continue
        rows = (ay > ys) != (by > ys)
        x_at = ax + (ys - ay) * (bx - ax) / (by - ay)
        inside ^= rows & (xs < x_at)
    mask[lo[1]:hi[1] + 1, lo[0]:hi[0] + 1] = inside
    return mask


def mirror(x, n):
    """Mirrored tiling of [0, n]: a photograph repeated without seams."""
    m = np.mod(x, 2 * n)
    return np.where(m > n, 2 * n - m, m)


def homogeneous(r, t):
    m = np.eye(4)
    m[:3, :3], m[:3, 3] = r, t
    return m.tolist()


def make(rng, w, h, model, args, photos):
    sc = Scene(rng, w, h, model, args, photos)
    img, xy = sc.table_image()
    img = sc.flat_clutter(img, xy)
    img = sc.shadow(img)
    img = sc.render_objects(img)
    buf, quality, blur = sc.camera_effects(img)
    r, t, pin, seen, visible = sc.vertex_truth()
    kd = {"fx": sc.k[0, 0], "fy": sc.k[1, 1], "cx": sc.k[0, 2], "cy": sc.k[1, 2]}
    if args.distortion:
        kd["distortion"] = dict(zip(["k1", "k2", "p1", "p2", "k3"], map(float, sc.dist)))
    m = sc.k @ np.hstack([r, t[:, None]])
    truth = {
        "model": model, "width": w, "height": h, "intrinsics": kd,
        "camera_T_object": homogeneous(r, t), "camera_matrix": m.tolist(),
        "vertices_px": seen.tolist(), "vertices_pinhole_px": pin.tolist(), "visible": visible,
        "object_px": sc.size_px, "jpeg_quality": quality, "blur_px": blur,
        "distractors": len(sc.solids) - 1,
    }
    return buf, truth, sc.guess(r, t)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--out", required=True)
    p.add_argument("--count", type=int, default=20, help="scenes per model")
    p.add_argument("--res", default="640x480")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--set", choices=["dev", "heldout"], default="dev")
    p.add_argument("--models", default=",".join(BUILTINS))
    p.add_argument("--min-px", dest="min_px", type=float, default=40)
    p.add_argument("--max-px", dest="max_px", type=float, default=300)
    p.add_argument("--focal-error", dest="focal_error", type=float, default=0.1)
    p.add_argument("--rot-deg", dest="rot_deg", type=float, default=10)
    p.add_argument("--trans-m", dest="trans_m", type=float, default=0.05)
    p.add_argument("--distortion", action="store_true", help="random OpenCV k1,k2,p1,p2 (k3 = 0)")
    p.add_argument("--guess-distortion", dest="guess_distortion", action="store_true",
                   help="put the true distortion in the guess's intrinsics")
    p.add_argument("--textured", type=float, default=0.3, help="probability that a face is photo-textured")
    p.add_argument("--low-contrast", dest="low_contrast", type=float, default=0.3,
                   help="probability that half the object's faces take the table's gray")
    p.add_argument("--clutter", type=int, default=8)
    p.add_argument("--distractors", type=int, default=2)
    p.add_argument("--blur", type=float, default=1.0)
    p.add_argument("--noise", type=float, default=4.0)
    p.add_argument("--jpeg-min", dest="jpeg_min", type=int, default=60)
    a = p.parse_args(argv)
    w, h = map(int, a.res.lower().split("x"))
    os.makedirs(a.out, exist_ok=True)
    # Disjoint seed streams: dev scenes from seed, held-out scenes from 1_000_000 + seed.
    base = a.seed + (1_000_000 if a.set == "heldout" else 0)
    photos = PHOTOS[a.set]
    for mi, model in enumerate(a.models.split(",")):
        for i in range(a.count):
            rng = np.random.default_rng([base, mi, i, w])
            for _attempt in range(20):
                try:
                    buf, truth, guess = make(rng, w, h, model, a, photos)
                except ValueError:
                    continue
                if sum(truth["visible"]) >= 4:
                    break
            name = f"{model}-{w}x{h}-{i:03d}"
            with open(os.path.join(a.out, name + ".jpg"), "wb") as f:
                f.write(buf.tobytes())
            for kind, obj in (("truth", truth), ("guess", guess)):
                with open(os.path.join(a.out, f"{name}.{kind}.json"), "w") as f:
                    json.dump(obj, f, indent=1)
    print(f"wrote {a.count * len(a.models.split(','))} scenes to {a.out}", file=sys.stderr)


if __name__ == "__main__":
    main()
