"""Renders a hand-held marker plate in true perspective over a photograph (independent of sim::render).

The plate (a dark square with 4 printed white disks and a large white disk in its middle) is a texture in
the plate's plane, warped into the image through the homography H = K [r1 r2 t] of its pose. The warp is made
on an 8x supersampled grid over the plate's bounding box only, then box-averaged down to pixels, so each disk
becomes a box-filtered true ellipse. Ground truth (see `ellipse_centre`): the centre of the image ellipse of
each disk, from the image conic H^-T C H^-1, NOT the projection of the disk's centre.

Pixel convention: the centre of pixel (column u, row v) is at (u, v).
"""

import numpy as np
import cv2

WIDTH, HEIGHT = 640, 480
FOCAL = 800.0
CX, CY = 319.5, 239.5
K = np.array([[FOCAL, 0.0, CX], [0.0, FOCAL, CY], [0.0, 0.0, 1.0]])

# Plate layout, metres, in the plate frame (z = 0 plane, normal +z towards the camera when facing it).
PLATE_HALF = 0.055
MARKS = np.array([[-0.038, -0.030], [0.036, -0.038], [0.040, 0.034], [-0.030, 0.040]])
MARK_R = 0.005
BIG_R = 0.016
PLATE_GRAY, DISK_GRAY = 0.16, 0.92

SUPER = 8
TEX_PPM = 10000.0  # texture pixels per metre (10 px/mm)


def _texture():
    n = int(round(2 * PLATE_HALF * TEX_PPM))
    # Coordinates of texture pixel centres, metres.
    x = (np.arange(n) + 0.5) / TEX_PPM - PLATE_HALF
    xx, yy = np.meshgrid(x, x)
    tex = np.full((n, n), PLATE_GRAY, np.float32)
    for (mx, my), r in [(m, MARK_R) for m in MARKS] + [((0.0, 0.0), BIG_R)]:
        d = np.hypot(xx - mx, yy - my)
        cov = np.clip(r * TEX_PPM - d * TEX_PPM + 0.5, 0.0, 1.0)
        tex = tex + (DISK_GRAY - PLATE_GRAY) * cov.astype(np.float32)
    return tex


TEXTURE = _texture()
# Texture pixel (i, j) -> plate metres.
TEX_TO_PLATE = np.array([[1 / TEX_PPM, 0, 0.5 / TEX_PPM - PLATE_HALF], [0, 1 / TEX_PPM, 0.5 / TEX_PPM - PLATE_HALF], [0, 0, 1]])


def rot(axis, angle):
    axis = np.asarray(axis, float)
    axis = axis / np.linalg.norm(axis)
    return cv2.Rodrigues(axis * angle)[0]


def plate_pose(centre, tilt, tilt_dir, spin):
    """camera_T_plate: plate facing the camera, turned by `spin` about its normal, then tilted by `tilt`
    about the in-image axis at angle `tilt_dir`; plate centre at `centre` (camera frame, m)."""
    face = np.diag([1.0, -1.0, -1.0])  # plate +z towards the camera
    r = rot([np.cos(tilt_dir), np.sin(tilt_dir), 0.0], tilt) @ face @ rot([0, 0, 1], spin)
    return r, np.asarray(centre, float)


def homography(r, t):
    """Plate (x, y, 1), metres -> image pixels."""
    return K @ np.column_stack([r[:, 0], r[:, 1], t])


def ellipse_centre(h, centre, radius):
    """Centre of the image ellipse of the disk (centre, radius) of the plate plane under homography h."""
    x0, y0 = centre
    c = np.array([[1, 0, -x0], [0, 1, -y0], [-x0, -y0, x0 * x0 + y0 * y0 - radius * radius]])
    hi = np.linalg.inv(h)
    q = hi.T @ c @ hi
    return np.linalg.solve(q[:2, :2], -q[:2, 2])


def ellipse_axes(h, centre, radius):
    """(semi-major, semi-minor) axes of the image ellipse, pixels."""
    x0, y0 = centre
    c = np.array([[1, 0, -x0], [0, 1, -y0], [-x0, -y0, x0 * x0 + y0 * y0 - radius * radius]])
    hi = np.linalg.inv(h)
    q = hi.T @ c @ hi
    ctr = np.linalg.solve(q[:2, :2], -q[:2, 2])
    k = -(ctr @ q[:2, 2] + q[2, 2])
    ev = np.linalg.eigvalsh(q[:2, :2] / k)
    return 1 / np.sqrt(ev.min()), 1 / np.sqrt(ev.max())


def project(h, pts):
    p = (h @ np.column_stack([pts, np.ones(len(pts))]).T).T
    return p[:, :2] / p[:, 2:]


def render_plate(h):
    """(premultiplied plate layer, coverage alpha), float32 images of the final size, for homography h."""
    corners = project(h, np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * PLATE_HALF)
    u0 = int(max(0, np.floor(corners[:, 0].min()) - 2))
    v0 = int(max(0, np.floor(corners[:, 1].min()) - 2))
    u1 = int(min(WIDTH, np.ceil(corners[:, 0].max()) + 3))
    v1 = int(min(HEIGHT, np.ceil(corners[:, 1].max()) + 3))
    layer = np.zeros((HEIGHT, WIDTH), np.float32)
    alpha = np.zeros((HEIGHT, WIDTH), np.float32)
    if u1 <= u0 or v1 <= v0:
        return layer, alpha
    s = SUPER
    # Final pixel coordinate u -> supersampled pixel index within the ROI: s (u - u0 + 0.5) - 0.5.
    to_ss = np.array([[s, 0, s * (0.5 - u0) - 0.5], [0, s, s * (0.5 - v0) - 0.5], [0, 0, 1]])
    m = to_ss @ h @ TEX_TO_PLATE
    size = (s * (u1 - u0), s * (v1 - v0))
    ss = cv2.warpPerspective(TEXTURE, m, size, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    ones = np.ones_like(TEXTURE)
    ssa = cv2.warpPerspective(ones, m, size, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    small = (u1 - u0, v1 - v0)
    layer[v0:v1, u0:u1] = cv2.resize(ss, small, interpolation=cv2.INTER_AREA)
    alpha[v0:v1, u0:u1] = cv2.resize(ssa, small, interpolation=cv2.INTER_AREA)
    return layer, alpha
