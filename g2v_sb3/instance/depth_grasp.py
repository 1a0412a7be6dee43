"""An indiscriminate top-down grasp chosen from a depth image alone: the object under a pixel, its centre and the
yaw that closes the fingers across it (no scene graph, no learning).

The depth image is turned into world points with the scene camera's calibration; the tray floor is the image's
dominant low plane; object points are those standing above it. From the seed pixel (where the goal's heatmap
peaks) the planner takes the object points around it, weighted by the heatmap where one is given (two touching
objects then split where the goal's evidence ends), and grasps their centroid, across their minor principal axis.

Example:
    >>> import numpy as np
    >>> from g2v_envs.cameras import CameraCalibration
    >>> k = np.array([[640.0, 0, 31.5], [0, 640.0, 31.5], [0, 0, 1]])  # 1.5 mm a pixel
    >>> down = np.diag([1.0, -1.0, -1.0, 1.0]) @ np.array([[1.0, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, -1], [0, 0, 0, 1]])
    >>> cal = CameraCalibration(k, down, 64, 64)  # 1 m above the floor z = 0, looking straight down
    >>> depth = np.full((64, 64), 1.0)
    >>> depth[28:36, 16:48] = 0.97  # a 3 cm high bar, 4.8 cm long along world x, 1.2 cm wide
    >>> plan = plan_grasp(depth, cal, seed=(32, 34))
    >>> abs(round(plan.x, 3)), abs(round(plan.y, 3)), round(abs(plan.yaw), 3), plan.on_object
    (0.0, 0.0, 1.571, True)
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from g2v_envs.cameras import CameraCalibration

#: Points this far above the estimated floor (metres) belong to an object.
OBJECT_HEIGHT = 0.006
#: Object points within this distance (metres, horizontally) of the seed point make up its object.
OBJECT_RADIUS = 0.035
#: Share of the image's points below which the floor lies (the tray floor fills most of a bin image).
FLOOR_QUANTILE = 0.3


@dataclass(frozen=True)
class GraspPlan:
    """A top-down grasp and where it came from.

    Attributes:
        x: world x of the grasp centre (metres).
        y: world y (metres).
        yaw: gripper yaw (radians) that closes the fingers across the object's minor axis.
        seed_pixel: (row, col) the plan started from.
        seed_point: ``(3,)`` world point seen at the seed pixel.
        on_object: an object stood near the seed (otherwise the grasp is at the seed point, yaw 0).
        n_points: object points the centre and yaw came from.
    """

    x: float
    y: float
    yaw: float
    seed_pixel: tuple[int, int]
    seed_point: np.ndarray
    on_object: bool
    n_points: int


def floor_height(points: np.ndarray) -> float:
    """The tray floor's height (metres, world z) from ``(H, W, 3)`` world points: the :data:`FLOOR_QUANTILE`
    quantile of their heights (the floor is the lowest surface, and most of the image).
    """
    return float(np.quantile(points[..., 2], FLOOR_QUANTILE))


@dataclass(frozen=True)
class DepthPoints:
    """A depth image's world points and the tray floor's height under them, made once per image
    (:func:`depth_points`) and handed to every planner step that reads them.

    Attributes:
        points: ``(H, W, 3)`` world points of the pixels (metres).
        floor: the tray floor's height (:func:`floor_height`, metres, world z).
    """

    points: np.ndarray
    floor: float


def depth_points(depth: np.ndarray, calibration: CameraCalibration) -> DepthPoints:
    """The world points of ``depth`` and the floor under them.

    Raises:
        ValueError: a depth image that is not the calibration's size.
    """
    depth = np.asarray(depth, dtype=np.float64)
    if depth.shape != (calibration.height, calibration.width):
        raise ValueError(f"depth of shape {depth.shape}: expected ({calibration.height}, {calibration.width})")
    points = calibration.depth_to_points(depth)
    return DepthPoints(points, floor_height(points))


def plan_grasp(depth: np.ndarray, calibration: CameraCalibration, seed: tuple[int, int],
               weights: np.ndarray | None = None, radius: float = OBJECT_RADIUS,
               scene: DepthPoints | None = None) -> GraspPlan:
    """Plan a grasp of the object at (or nearest to) pixel ``seed``.

    Args:
        depth: ``(H, W)`` metres along the optical axis (an env's ``info["scene_depth"]``).
        calibration: the scene camera's (``info["scene_calibration"]``).
        seed: (row, col) of the pixel to grasp at.
        weights: ``(H, W)`` non-negative weights of the pixels (e.g. the goal's heatmap, upsampled), or None.
        radius: object points within this horizontal distance (metres) of the seed take part.
        scene: ``depth``'s :func:`depth_points`, where the caller already made them.

    Returns:
        The plan; when no object point lies within ``radius``, a grasp at the seed's point with yaw 0.
    """
    depth = np.asarray(depth, dtype=np.float64)
    if depth.shape != (calibration.height, calibration.width):
        raise ValueError(f"depth of shape {depth.shape}: expected ({calibration.height}, {calibration.width})")
    row, col = int(seed[0]), int(seed[1])
    if not (0 <= row < depth.shape[0] and 0 <= col < depth.shape[1]):
        raise ValueError(f"seed=({row}, {col}): expected a pixel of the {depth.shape} image")
    scene = scene if scene is not None else depth_points(depth, calibration)
    points, floor = scene.points, scene.floor
    seed_point = points[row, col]
    is_object = points[..., 2] > floor + OBJECT_HEIGHT
    if not is_object[row, col]:
        # The peak fell beside the object (heatmap cells are 4 px): start from the nearest object pixel.
        rows, cols = np.nonzero(is_object)
        if rows.size:
            k = int(np.argmin((rows - row) ** 2 + (cols - col) ** 2))
            if (rows[k] - row) ** 2 + (cols[k] - col) ** 2 <= 9:
                seed_point = points[rows[k], cols[k]]
    near = is_object & (np.linalg.norm(points[..., :2] - seed_point[:2], axis=-1) < radius)
    w = near.astype(np.float64)
    if weights is not None:
        weights = np.asarray(weights, dtype=np.float64)
        if weights.shape != depth.shape:
            raise ValueError(f"weights of shape {weights.shape}: expected {depth.shape}")
        w = w * np.clip(weights, 0.0, None)
    if np.count_nonzero(w) < 3:
        return GraspPlan(float(seed_point[0]), float(seed_point[1]), 0.0, (row, col), seed_point, False,
                         int(np.count_nonzero(w)))
    xy = points[..., :2][w > 0]
    centre, yaw = across(xy, w[w > 0])
    return GraspPlan(float(centre[0]), float(centre[1]), yaw, (row, col), seed_point, True, len(xy))


def indiscriminate_plan(depth: np.ndarray, calibration: CameraCalibration, rng: np.random.Generator,
                        workspace: tuple[np.ndarray, np.ndarray], radius: float = 0.025) -> GraspPlan:
    """An indiscriminate grasp: the object under a random pixel of a random blob of the pixels inside
    ``workspace`` that stand above the floor (:func:`grasp_proposals` with ``n=1``), planned by
    :func:`plan_grasp`. No goal,
    no learning: the indiscriminate policy of Algorithm 1's goal phase and of its exploration.

    Args:
        depth: ``(H, W)`` metres along the optical axis.
        calibration: the scene camera's.
        rng: draws the pixel.
        workspace: (low, high) world (x, y) corners where grasps may go (an env's ``pose_workspace``): the tray's
            walls stand above its floor too, and lie outside it.
        radius: object points within this horizontal distance of the seed point take part.

    Returns:
        The plan; with no object pixel in view, a grasp at a uniformly drawn pixel.
    """
    return grasp_proposals(depth, calibration, rng, workspace, 1, radius)[0]


def grasp_proposals(depth: np.ndarray, calibration: CameraCalibration, rng: np.random.Generator,
                    workspace: tuple[np.ndarray, np.ndarray], n: int, radius: float = 0.025) -> list[GraspPlan]:
    """``n`` indiscriminate grasps: the candidates a critic chooses among. The object pixels in the workspace are
    split into connected blobs (an object, or objects that touch), and the seeds are spread evenly over the blobs
    (a random pixel of each, the blobs in a random order), so that a small object is proposed as often as a large
    one.
    """
    depth = np.asarray(depth, dtype=np.float64)
    if depth.shape != (calibration.height, calibration.width):
        raise ValueError(f"depth of shape {depth.shape}: expected ({calibration.height}, {calibration.width})")
    if n < 1:
        raise ValueError(f"n={n}: expected at least one proposal")
    points = calibration.depth_to_points(depth)
    lo, hi = (np.asarray(c, dtype=np.float64) for c in workspace)
    inside = np.all((points[..., :2] >= lo) & (points[..., :2] <= hi), axis=-1)
    mask = inside & (points[..., 2] > floor_height(points) + OBJECT_HEIGHT)
    n_labels, labels = cv2.connectedComponents(mask.astype(np.uint8), connectivity=8)
    blobs = [np.argwhere(labels == k) for k in range(1, n_labels)]
    if not blobs:
        seeds = [(int(rng.integers(depth.shape[0])), int(rng.integers(depth.shape[1]))) for _ in range(n)]
    else:
        order = rng.permutation(len(blobs))
        seeds = []
        for i in range(n):
            blob = blobs[order[i % len(blobs)]]
            row, col = blob[int(rng.integers(len(blob)))]
            seeds.append((int(row), int(col)))
    return [plan_grasp(depth, calibration, seed, radius=radius) for seed in seeds]


#: Height steps (metres) between neighbouring pixels from which two touching objects are told apart.
EDGE_HEIGHT = 0.008
#: Segments of fewer pixels are noise (a corner of the tray, a sliver between two objects).
MIN_SEGMENT_PIXELS = 4
#: Clearance (metres) beyond which another object no longer makes a segment harder to grasp.
CLEARANCE_CAP = 0.03


@dataclass(frozen=True)
class Segment:
    """One object as the depth image shows it, and the grasp planned for it.

    Attributes:
        label: its label in :func:`segment_objects`' image.
        plan: the grasp: the centre of the segment's box along its principal axes, the fingers closing across the
            minor axis (the privileged scripted grasp's rule, on what the camera sees).
        n_pixels: pixels of the segment.
        top: its highest point above the floor (metres).
        width: its extent across the minor axis, along which the fingers close (metres).
        length: its extent along the major axis (metres).
        clearance: horizontal distance (metres) from the grasp centre to the nearest pixel of another object.
        score: how likely the grasp holds, for ranking (:data:`n_pixels` times the clearance, capped at
            :data:`CLEARANCE_CAP`: large, free-standing objects hold most often).
    """

    label: int
    plan: GraspPlan
    n_pixels: int
    top: float
    width: float
    length: float
    clearance: float
    score: float


def segment_objects(depth: np.ndarray, calibration: CameraCalibration, workspace: tuple[np.ndarray, np.ndarray],
                    edge: float = EDGE_HEIGHT, min_pixels: int = MIN_SEGMENT_PIXELS,
                    scene: DepthPoints | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Objects segmented from a depth image: the pixels inside ``workspace`` that stand above the tray floor, split
    where the height steps by ``edge`` or more between neighbours (one object on or beside another), each part
    then grown back over the step pixels it borders.

    Args:
        depth: ``(H, W)`` metres along the optical axis (an env's ``info["scene_depth"]``).
        calibration: the scene camera's (``info["scene_calibration"]``).
        workspace: (low, high) world (x, y) corners where grasps may go (an env's ``pose_workspace``).
        edge: the height step (metres) that separates two objects.
        min_pixels: smaller parts are noise (their pixels join a neighbour, or nothing).
        scene: ``depth``'s :func:`depth_points`, where the caller already made them.

    Returns:
        ``(labels, points)``: ``(H, W)`` int32 labels (0: floor, walls and noise; 1..K: one segment each) and the
        ``(H, W, 3)`` world points of the pixels.

    Raises:
        ValueError: a depth image that is not the calibration's size.
    """
    depth = np.asarray(depth, dtype=np.float64)
    if depth.shape != (calibration.height, calibration.width):
        raise ValueError(f"depth of shape {depth.shape}: expected ({calibration.height}, {calibration.width})")
    scene = scene if scene is not None else depth_points(depth, calibration)
    points = scene.points
    lo, hi = (np.asarray(c, dtype=np.float64) for c in workspace)
    inside = np.all((points[..., :2] >= lo) & (points[..., :2] <= hi), axis=-1)
    height = (points[..., 2] - scene.floor).astype(np.float32)
    mask = inside & (height > OBJECT_HEIGHT)
    kernel = np.ones((3, 3), np.uint8)
    step = cv2.dilate(height, kernel) - cv2.erode(height, kernel)  # the largest height step to a neighbour
    n, labels = cv2.connectedComponents((mask & (step < edge)).astype(np.uint8), connectivity=4)
    sizes = np.bincount(labels.ravel(), minlength=n)
    keep = sizes >= min_pixels
    keep[0] = False
    labels = np.where(keep[labels], labels, 0).astype(np.int32)
    for _ in range(max(depth.shape)):  # grow the parts back over the step pixels, a ring at a time
        todo = mask & (labels == 0)
        grown = cv2.dilate(labels.astype(np.float32), kernel).astype(np.int32)
        new = todo & (grown > 0)
        if not new.any():
            break
        labels[new] = grown[new]
    rest = mask & (labels == 0)  # parts with no core at all (a thin object is all edge): each its own segment
    if rest.any():
        n_rest, rest_labels = cv2.connectedComponents(rest.astype(np.uint8), connectivity=8)
        sizes = np.bincount(rest_labels[rest], minlength=n_rest)
        big = rest & (sizes[rest_labels] >= min_pixels)
        labels[big] = rest_labels[big] + labels.max()
    _, dense = np.unique(labels, return_inverse=True)  # 1..K without gaps (0 stays 0: it is the smallest)
    dense = dense.reshape(labels.shape).astype(np.int32)
    return (dense if (labels == 0).any() else dense + 1), points


def segment_grasps(depth: np.ndarray, calibration: CameraCalibration,
                   workspace: tuple[np.ndarray, np.ndarray]) -> list[Segment]:
    """Every segment of :func:`segment_objects` with its grasp, best :attr:`Segment.score` first."""
    scene = depth_points(depth, calibration)
    labels, points = segment_objects(depth, calibration, workspace, scene=scene)
    return _segments(labels, points, points[..., 2] - scene.floor)


def _segments(labels: np.ndarray, points: np.ndarray, height: np.ndarray) -> list[Segment]:
    segments = []
    for label in range(1, int(labels.max()) + 1):
        inside = labels == label
        if not inside.any():
            continue
        xy = points[..., :2][inside]
        _, centre, yaw, width, length = _box(xy)
        plan = _plan_at(centre, yaw, points, inside)
        others = points[..., :2][(labels > 0) & ~inside]
        clearance = float(np.min(np.linalg.norm(others - centre, axis=1))) if len(others) else 1.0
        segments.append(Segment(label, plan, int(inside.sum()), float(height[inside].max()),
                                width, length, clearance,
                                float(inside.sum() * min(clearance, CLEARANCE_CAP))))
    return sorted(segments, key=lambda s: -s.score)


def across(xy: np.ndarray, weights: np.ndarray) -> tuple[np.ndarray, float]:
    """The weighted centroid of ``(N, 2)`` world points and the gripper yaw (radians, in [-pi/2, pi/2)) that closes
    the fingers along their minor principal axis.
    """
    w = weights / weights.sum()
    centre = (w[:, None] * xy).sum(axis=0)
    d = xy - centre
    cov = (w[:, None, None] * d[:, :, None] * d[:, None, :]).sum(axis=0)
    minor = np.linalg.eigh(cov)[1][:, 0]
    # Fingers close along the gripper's x axis, which a positive yaw turns clockwise seen from above (the gripper
    # points down): turn it onto the minor axis.
    yaw = -float(np.arctan2(minor[1], minor[0]))
    return centre, (yaw + np.pi / 2) % np.pi - np.pi / 2


#: Heightmap cell (metres) of :func:`height_map` and of the critic's crops.
CELL = 0.004
#: Crop side (cells) around a grasp centre, in the gripper's frame (:func:`grasp_crop`): 9.6 cm.
CROP = 24
#: Segments of at least this many pixels also get grasps at the centres of their two halves (2-means), since
#: most large segments are two touching objects.
SPLIT_PIXELS = 24
#: How each candidate of :func:`grasp_candidates` was made (its index is the ``kind`` feature).
KINDS = ("box", "box_turned", "centroid", "half", "top")


@dataclass(frozen=True)
class Candidate:
    """A grasp proposal from a segment, for a grasp-success critic to rank.

    Attributes:
        segment: the segment it comes from.
        plan: the grasp.
        kind: index into :data:`KINDS`.
    """

    segment: Segment
    plan: GraspPlan
    kind: int


def _box(xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, float, float, float]:
    """``(N, 2)`` points' centroid, the centre of their box along their principal axes, the yaw that closes the
    fingers across the minor axis (:func:`across`), and the box's extent across and along (metres).
    """
    centroid, yaw = across(xy, np.ones(len(xy)))
    minor = np.array([np.cos(-yaw), np.sin(-yaw)])  # the closing direction (see across)
    major = np.array([-minor[1], minor[0]])
    a, b = (xy - centroid) @ minor, (xy - centroid) @ major
    centre = centroid + minor * 0.5 * (a.min() + a.max()) + major * 0.5 * (b.min() + b.max())
    return centroid, centre, yaw, float(a.max() - a.min()), float(b.max() - b.min())


def _box_plan(xy: np.ndarray, points: np.ndarray, inside: np.ndarray) -> GraspPlan:
    _, centre, yaw, _, _ = _box(xy)
    return _plan_at(centre, yaw, points, inside)


def _plan_at(centre: np.ndarray, yaw: float, points: np.ndarray, inside: np.ndarray) -> GraspPlan:
    rows, cols = np.nonzero(inside)
    k = int(np.argmin(np.linalg.norm(points[rows, cols, :2] - centre, axis=1)))
    row, col = int(rows[k]), int(cols[k])
    return GraspPlan(float(centre[0]), float(centre[1]), float(yaw), (row, col), points[row, col], True,
                     int(inside.sum()))


def grasp_candidates(depth: np.ndarray, calibration: CameraCalibration,
                     workspace: tuple[np.ndarray, np.ndarray], scene: DepthPoints | None = None) -> list[Candidate]:
    """Several grasps of every segment of :func:`segment_grasps`: its box centre across the minor axis (the
    segment plan) and across the major axis, its centroid, the box centres of its two halves when it is large
    (:data:`SPLIT_PIXELS`), and the box centre of its top part (the pixels within 1.5 cm of its highest point: the
    object on top of a pile). Segments in :func:`segment_grasps`' order, their candidates in :data:`KINDS` order.
    ``scene``: ``depth``'s :func:`depth_points`, where the caller already made them.
    """
    scene = scene if scene is not None else depth_points(depth, calibration)
    labels, points = segment_objects(depth, calibration, workspace, scene=scene)
    height = points[..., 2] - scene.floor
    out = []
    for seg in _segments(labels, points, height):
        inside = labels == seg.label
        xy = points[..., :2][inside]
        out.append(Candidate(seg, seg.plan, 0))
        centroid, centre, yaw, _, _ = _box(xy)
        turned = (yaw + np.pi) % np.pi - np.pi / 2  # a quarter turn, folded into [-pi/2, pi/2)
        out.append(Candidate(seg, _plan_at(centre, turned, points, inside), 1))
        out.append(Candidate(seg, _plan_at(centroid, yaw, points, inside), 2))
        if seg.n_pixels >= SPLIT_PIXELS:
            assignment = _halves(xy)
            for part in (0, 1):
                half = assignment == part
                if half.sum() >= MIN_SEGMENT_PIXELS:
                    sub = inside.copy()
                    sub[inside] = half
                    out.append(Candidate(seg, _box_plan(xy[half], points, sub), 3))
        top = inside & (height > seg.top - 0.015)
        if MIN_SEGMENT_PIXELS <= top.sum() < seg.n_pixels:
            out.append(Candidate(seg, _box_plan(points[..., :2][top], points, top), 4))
    return out


def _halves(xy: np.ndarray) -> np.ndarray:
    """0/1 for each of ``(N, 2)`` points: the split along their major axis that leaves the least variance of
    their projections on it (a 1-D 2-means, exact and deterministic).
    """
    d = xy - xy.mean(axis=0)
    major = np.linalg.eigh(d.T @ d)[1][:, 1]
    t = d @ major
    order = np.argsort(t, kind="stable")
    ts = t[order]
    n = len(ts)
    k = np.arange(1, n)
    c1, c2 = np.cumsum(ts)[:-1], ts.sum() - np.cumsum(ts)[:-1]
    between = c1 ** 2 / k + c2 ** 2 / (n - k)  # maximising it minimises the within-halves variance
    cut = int(np.argmax(between)) + 1
    out = np.ones(n, dtype=np.int64)
    out[order[:cut]] = 0
    return out


def height_map(points: np.ndarray, workspace: tuple[np.ndarray, np.ndarray], cell: float = CELL,
               margin: float = 0.05, floor: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """A top-down heightmap (metres above the floor) of ``(H, W, 3)`` world points over ``workspace`` plus
    ``margin``: the highest point in each ``cell``, cells that no point falls in filled from their neighbours.
    ``floor``: the floor's height where the caller has it (default :func:`floor_height` of ``points``).

    Returns:
        ``(heights, origin)``: the ``(rows, cols)`` float32 map, row ``i`` at world x ``origin[0] + (i + 0.5) *
        cell``, column ``j`` at world y ``origin[1] + (j + 0.5) * cell``; and the ``(2,)`` origin.
    """
    lo = np.asarray(workspace[0], dtype=np.float64) - margin
    hi = np.asarray(workspace[1], dtype=np.float64) + margin
    shape = np.ceil((hi - lo) / cell).astype(int)
    z = points[..., 2] - (floor_height(points) if floor is None else floor)
    ij = np.floor((points[..., :2].reshape(-1, 2) - lo) / cell).astype(int)
    ok = np.all((ij >= 0) & (ij < shape), axis=1)
    flat = np.full(int(shape[0] * shape[1]), -np.inf, dtype=np.float64)
    np.maximum.at(flat, ij[ok, 0] * shape[1] + ij[ok, 1], z.reshape(-1)[ok])
    heights = flat.reshape(shape)
    empty = ~np.isfinite(heights)
    heights[empty] = 0.0
    heights = heights.astype(np.float32)
    for _ in range(4):  # a camera pixel covers more than a cell: fill the gaps ring by ring, from the highest
        if not empty.any():
            break
        filled = cv2.dilate(heights, np.ones((3, 3), np.uint8))
        new = empty & (filled > 0)
        heights[new] = filled[new]
        empty &= ~new
    return heights, lo


def grasp_crop(heights: np.ndarray, origin: np.ndarray, plan: GraspPlan, size: int = CROP,
               cell: float = CELL) -> np.ndarray:
    """The ``(size, size)`` patch of a :func:`height_map` around ``plan``'s centre in the gripper's frame: columns
    run along the fingers' closing direction, rows along the fingers' faces, one ``cell`` apart.
    """
    c, s = np.cos(-plan.yaw), np.sin(-plan.yaw)
    close, face = np.array([c, s]), np.array([-s, c])
    k = (np.arange(size) - (size - 1) / 2) * cell
    world = np.array([plan.x, plan.y]) + k[:, None, None] * face + k[None, :, None] * close
    map_xy = ((world - origin) / cell - 0.5).astype(np.float32)
    # cv2.remap reads (x: column, y: row): the map's columns are world y, its rows world x.
    return cv2.remap(heights, map_xy[..., 1], map_xy[..., 0], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)


__all__ = ["CELL", "CROP", "KINDS", "Candidate", "GraspPlan", "Segment", "across", "floor_height",
           "grasp_candidates", "grasp_crop", "grasp_proposals", "height_map", "indiscriminate_plan", "plan_grasp",
           "segment_grasps", "segment_objects"]
