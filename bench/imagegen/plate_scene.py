"""A camera frame of the marker plate: photographic background, clutter, the plate (plate_render), an
optional occluder, lighting gradient, vignetting, motion blur (by averaging sub-exposure renders), noise
and JPEG. Everything is drawn by numpy/OpenCV from scikit-image's photographs; nothing from servograsp."""

import numpy as np
import cv2
from skimage import data

import plate_render as pr

PHOTOS = ["astronaut", "camera", "coffee", "chelsea", "coins", "moon", "rocket", "clock", "grass", "gravel",
          "brick", "hubble_deep_field"]


def photo(name, rng):
    """A 640x480 gray crop of a scikit-image photograph, rescaled at random, float in 0..255."""
    im = getattr(data, name)()
    if im.ndim == 3:
        im = cv2.cvtColor(im[..., :3], cv2.COLOR_RGB2GRAY)
    im = im.astype(np.float32)
    scale = max(pr.WIDTH / im.shape[1], pr.HEIGHT / im.shape[0]) * rng.uniform(1.0, 1.6)
    im = cv2.resize(im, (int(np.ceil(im.shape[1] * scale)), int(np.ceil(im.shape[0] * scale))),
                    interpolation=cv2.INTER_LINEAR)
    u0 = rng.integers(0, im.shape[1] - pr.WIDTH + 1)
    v0 = rng.integers(0, im.shape[0] - pr.HEIGHT + 1)
    return im[v0:v0 + pr.HEIGHT, u0:u0 + pr.WIDTH].copy()


def clutter(img, rng, n_blobs, big_disk, avoid):
    """Draws white blobs (ellipses of many sizes and shapes), highlights and optionally a large white disk
    onto the background, away from the points `avoid` (the plate's image, which is drawn over it anyway)."""
    def far(u, v, margin):
        return all(np.hypot(u - a[0], v - a[1]) > margin for a in avoid)

    for _ in range(n_blobs):
        for _try in range(20):
            u, v = rng.uniform(10, pr.WIDTH - 10), rng.uniform(10, pr.HEIGHT - 10)
            if far(u, v, 40):
                break
        a = rng.uniform(2.0, 22.0)
        b = a * rng.uniform(0.2, 1.0)
        val = rng.uniform(170, 255)
        sh = 16
        cv2.ellipse(img, (int(u * sh), int(v * sh)), (int(a * sh), int(b * sh)), rng.uniform(0, 180), 0, 360,
                    float(val), -1, cv2.LINE_AA, 4)
    if big_disk:
        u, v = rng.uniform(60, pr.WIDTH - 60), rng.uniform(60, pr.HEIGHT - 60)
        r = rng.uniform(25, 55)
        cv2.circle(img, (int(u * 16), int(v * 16)), int(r * 16), float(rng.uniform(200, 245)), -1, cv2.LINE_AA, 4)


def highlights(img, rng, n, near):
    """Specular spots: Gaussian bright blobs (sigma 0.7-3 px), some near the given points."""
    vv, uu = np.mgrid[0:pr.HEIGHT, 0:pr.WIDTH].astype(np.float32)
    for k in range(n):
        if near is not None and k % 2 == 0:
            c = near[rng.integers(len(near))]
            u, v = c[0] + rng.uniform(-25, 25), c[1] + rng.uniform(-25, 25)
        else:
            u, v = rng.uniform(0, pr.WIDTH), rng.uniform(0, pr.HEIGHT)
        s = rng.uniform(0.7, 3.0)
        r = int(4 * s + 2)
        u0, u1 = max(0, int(u) - r), min(pr.WIDTH, int(u) + r + 1)
        v0, v1 = max(0, int(v) - r), min(pr.HEIGHT, int(v) + r + 1)
        if u1 <= u0 or v1 <= v0:
            continue
        g = np.exp(-((uu[v0:v1, u0:u1] - u) ** 2 + (vv[v0:v1, u0:u1] - v) ** 2) / (2 * s * s))
        img[v0:v1, u0:u1] += rng.uniform(80, 200) * g


def lighting(rng, strength):
    """Multiplicative gain: a linear gradient across the image times a radial vignetting."""
    vv, uu = np.mgrid[0:pr.HEIGHT, 0:pr.WIDTH].astype(np.float32)
    gx, gy = rng.uniform(-1, 1, 2) * 0.5 * strength
    grad = 1.0 + gx * (uu - pr.CX) / pr.WIDTH + gy * (vv - pr.CY) / pr.HEIGHT
    rr = ((uu - pr.CX) ** 2 + (vv - pr.CY) ** 2) / (pr.CX ** 2 + pr.CY ** 2)
    vig = 1.0 - 0.4 * strength * rr
    return grad * vig


def expose(poses, gain, background, occluder, occluder_gray):
    """The frame for the sub-exposure poses (list of (R, t)): the plate layers averaged over the exposure
    (motion blur), composited over the background, the occluder (polygon, pixels) over all, times the gain.
    Returns (image float 0..255, per-mark truth: mean image-ellipse centres over the exposure)."""
    acc = np.zeros_like(background)
    centres = np.zeros((len(pr.MARKS), 2))
    for r, t in poses:
        h = pr.homography(r, t)
        layer, alpha = pr.render_plate(h)
        acc += layer * 255.0 + (1.0 - alpha) * background
        centres += np.array([pr.ellipse_centre(h, m, pr.MARK_R) for m in pr.MARKS])
    img = acc / len(poses)
    centres /= len(poses)
    if occluder is not None:
        cv2.fillPoly(img, [np.round(np.asarray(occluder) * 16).astype(np.int32)], float(occluder_gray),
                     cv2.LINE_AA, 4)
    return img * gain, centres


def degrade(img, rng, sigma, quality):
    """Gaussian noise of `sigma` gray levels, rounding, then JPEG at `quality` (None: lossless). Returns the
    encoded bytes and their extension."""
    noisy = np.clip(np.round(img + rng.normal(0.0, sigma, img.shape)), 0, 255).astype(np.uint8)
    if quality is None:
        ok, buf = cv2.imencode(".png", noisy)
        return buf.tobytes(), "png"
    ok, buf = cv2.imencode(".jpg", noisy, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    return buf.tobytes(), "jpg"


def mark_info(r, t):
    """Per mark: semi-axes (pixels), viewing angle from the plate normal (degrees), and whether its whole
    ellipse lies at least 2 px inside the image."""
    h = pr.homography(r, t)
    out = []
    n = r[:, 2]
    for m in pr.MARKS:
        a, b = pr.ellipse_axes(h, m, pr.MARK_R)
        c = pr.ellipse_centre(h, m, pr.MARK_R)
        p = r @ np.array([m[0], m[1], 0.0]) + t
        ang = np.degrees(np.arccos(abs(n @ p) / np.linalg.norm(p)))
        inside = a + 2 <= c[0] <= pr.WIDTH - 1 - a - 2 and a + 2 <= c[1] <= pr.HEIGHT - 1 - a - 2
        out.append((a, b, ang, inside))
    return out
