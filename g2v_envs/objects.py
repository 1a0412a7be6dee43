"""The object catalogue: which meshes make the training and test objects, and their seeded textures.

PyBullet ships 1000 procedural meshes (``pybullet_data/random_urdfs/NNN``), each with one flat colour and no
texture coordinates. Identity must not be one colour, so every object used here gets its own texture: a seeded
two- or three-colour pattern mapped onto the mesh by a spherical projection. The textured copies (OBJ with UVs,
PNG, URDF) are written once to a cache folder; nothing is downloaded.

Object sets (``object_set=``):

- ``"paper"`` (default): mirrors the paper's simulation, 44 training and 15 test objects, mutually exclusive, each
  with a unique mesh and texture. A few objects of each split share a near-white palette, as the paper's white
  objects did, so that some objects look alike.
- ``"procedural"``: all 900 training / 100 test meshes with PyBullet's split rule (test = folders ending in 0).
"""

from __future__ import annotations

import functools
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

OBJECT_SETS = ("paper", "procedural")
SPLITS = ("train", "test")
#: Mesh scale of the procedural objects (their URDFs use 0.015).
MESH_SCALE = 0.015
_N_PAPER = {"train": 44, "test": 15}
#: Seed of the fixed choice of the paper set's meshes: part of the set's definition, never an env seed.
_CATALOGUE_SEED = 2018
_TEXTURE_SIZE = 64
#: Objects whose every side exceeds this (metres) cannot be grasped by the open gripper (~10 cm).
_MAX_NARROW_SIDE = 0.075
_VERSION = "1"


@dataclass(frozen=True)
class ObjectSpec:
    """One object.

    Attributes:
        object_id: index of its mesh among the 1000 procedural meshes; unique across splits and sets.
        split: ``"train"`` or ``"test"``.
        is_white: whether it belongs to the look-alike near-white group.
    """

    object_id: int
    split: str
    is_white: bool = False

    @property
    def name(self) -> str:
        """Short name, e.g. ``obj017``."""
        return f"obj{self.object_id:03d}"


def data_path() -> Path:
    """Folder of ``pybullet_data`` (found without importing pybullet itself)."""
    import importlib.util

    spec = importlib.util.find_spec("pybullet_data")
    if spec is None or spec.origin is None:
        raise RuntimeError("pybullet_data is missing: install pybullet (pip install pybullet==3.2.7)")
    return Path(spec.origin).parent


def _mesh_path(object_id: int) -> Path:
    return data_path() / "random_urdfs" / f"{object_id:03d}" / f"{object_id:03d}.obj"


def _split_of(object_id: int) -> str:
    # PyBullet's rule (fixed in bullet3 PR #2159): folders whose name ends in 0 are the test split.
    return "test" if object_id % 10 == 0 else "train"


def _read_vertices_faces(path: Path) -> tuple[np.ndarray, list[list[int]]]:
    vertices: list[list[float]] = []
    faces: list[list[int]] = []
    with open(path) as f:
        for line in f:
            if line.startswith("v "):
                vertices.append([float(x) for x in line.split()[1:4]])
            elif line.startswith("f "):
                faces.append([int(tok.split("/")[0]) for tok in line.split()[1:]])
    return np.asarray(vertices, dtype=np.float64), faces


@functools.cache
def mesh_vertices(object_id: int) -> np.ndarray:
    """``(N, 3)`` vertices of an object's mesh in its own frame, unscaled (read-only)."""
    vertices, _ = _read_vertices_faces(_mesh_path(object_id))
    vertices.setflags(write=False)
    return vertices


@functools.cache
def mesh_extents(object_id: int) -> tuple[float, float, float]:
    """Sizes (metres) of the mesh's bounding box along its own axes, sorted ascending."""
    vertices = mesh_vertices(object_id)
    ext = (vertices.max(axis=0) - vertices.min(axis=0)) * MESH_SCALE
    a, b, c = sorted(float(e) for e in ext)
    return a, b, c


@functools.cache
def object_set(name: str = "paper", split: str = "train") -> tuple[ObjectSpec, ...]:
    """The objects of one split of a set.

    Args:
        name: ``"paper"`` (44/15 objects) or ``"procedural"`` (900/100).
        split: ``"train"`` (seen objects) or ``"test"`` (unseen objects).

    Raises:
        ValueError: on an unknown set or split.
    """
    if name not in OBJECT_SETS:
        raise ValueError(f"object_set={name!r}: expected one of {OBJECT_SETS}")
    if split not in SPLITS:
        raise ValueError(f"object_split={split!r}: expected one of {SPLITS}")
    ids = [i for i in range(1000) if _split_of(i) == split]
    if name == "procedural":
        return tuple(ObjectSpec(i, split) for i in ids)
    rng = np.random.default_rng([_CATALOGUE_SEED, SPLITS.index(split)])
    chosen: list[int] = []
    for i in rng.permutation(ids):
        if mesh_extents(int(i))[0] <= _MAX_NARROW_SIDE:
            chosen.append(int(i))
        if len(chosen) == _N_PAPER[split]:
            break
    n_white = 4 if split == "train" else 3
    return tuple(ObjectSpec(i, split, is_white=k < n_white) for k, i in enumerate(sorted(chosen)))


# --------------------------------------------------------------------------------------------------------------
# textures and textured assets


def make_texture(object_id: int, is_white: bool = False, size: int = _TEXTURE_SIZE) -> np.ndarray:
    """A seeded pattern texture, ``(size, size, 3)`` uint8 RGB, a function of the object id alone."""
    rng = np.random.default_rng([_CATALOGUE_SEED, 7, object_id])
    if is_white:
        base = rng.uniform(225, 250, 3)
        colours = [base, base - rng.uniform(15, 35, 3)]
    else:
        hues = (rng.uniform(0, 180) + np.array([0.0, rng.uniform(40, 140), rng.uniform(60, 120)])) % 180
        colours = []
        for k, h in enumerate(hues):
            sat = rng.uniform(120, 255) if k != 1 else rng.uniform(30, 255)
            val = rng.uniform(90, 255)
            hsv = np.array([[[h, sat, val]]], dtype=np.uint8)
            colours.append(cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)[0, 0].astype(np.float64))
    n = len(colours)
    yy, xx = np.mgrid[0:size, 0:size] / size
    kind = int(rng.integers(0, 5))
    freq = int(rng.integers(2, 6))
    if kind == 0:  # stripes at a random angle
        ang = rng.uniform(0, np.pi)
        t = np.cos(ang) * xx + np.sin(ang) * yy
        labels = np.floor(t * freq * 2).astype(int) % n
    elif kind == 1:  # checker
        labels = (np.floor(xx * freq * 2) + np.floor(yy * freq)).astype(int) % 2
    elif kind == 2:  # dots on a ground
        cx, cy = (xx * freq) % 1 - 0.5, (yy * freq) % 1 - 0.5
        labels = (cx**2 + cy**2 < rng.uniform(0.04, 0.12)).astype(int)
    elif kind == 3:  # bands (top/bottom of the projection)
        labels = np.floor(yy * freq).astype(int) % n
    else:  # blotches: thresholded smooth noise
        noise = cv2.resize(rng.random((4, 4)), (size, size), interpolation=cv2.INTER_CUBIC)
        labels = (noise > np.median(noise)).astype(int)
    palette = np.stack(colours)
    image = palette[labels % n]
    return np.clip(image, 0, 255).astype(np.uint8)


def asset_dir() -> Path:
    """Cache folder of the textured assets (``G2V_ASSET_DIR`` or a folder under the system temp dir)."""
    root = os.environ.get("G2V_ASSET_DIR")
    base = Path(root) if root else Path(tempfile.gettempdir()) / "grasp2vec-gym-assets"
    return base / f"v{_VERSION}"


def _atomic_write(path: Path, data: bytes) -> None:
    # Parallel workers may write the same asset: write a private file, then rename over (atomic on POSIX).
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_bytes(data)
    os.replace(tmp, path)


def _textured_obj(vertices: np.ndarray, faces: list[list[int]]) -> str:
    centre = 0.5 * (vertices.max(axis=0) + vertices.min(axis=0))
    d = vertices - centre
    r = np.linalg.norm(d, axis=1) + 1e-9
    u = 0.5 + np.arctan2(d[:, 1], d[:, 0]) / (2 * np.pi)
    v = 0.5 + np.arcsin(np.clip(d[:, 2] / r, -1, 1)) / np.pi
    lines = [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in vertices]
    lines += [f"vt {a:.5f} {b:.5f}" for a, b in zip(u, v, strict=True)]
    lines += ["f " + " ".join(f"{i}/{i}" for i in face) for face in faces]
    return "\n".join(lines) + "\n"


def textured_urdf(spec: ObjectSpec) -> tuple[Path, Path]:
    """Paths of the object's URDF (textured visual mesh, original collision mesh) and of its texture PNG,
    writing them to :func:`asset_dir` the first time.
    """
    folder = asset_dir() / spec.name
    urdf, png = folder / f"{spec.name}.urdf", folder / f"{spec.name}.png"
    if urdf.exists() and png.exists():
        return urdf, png
    folder.mkdir(parents=True, exist_ok=True)
    mesh = _mesh_path(spec.object_id)
    vertices, faces = _read_vertices_faces(mesh)
    obj = folder / f"{spec.name}.obj"
    _atomic_write(obj, _textured_obj(vertices, faces).encode())
    ok, buf = cv2.imencode(".png", make_texture(spec.object_id, spec.is_white)[:, :, ::-1])
    if not ok:
        raise RuntimeError(f"could not encode the texture of {spec.name}")
    _atomic_write(png, buf.tobytes())
    s = MESH_SCALE
    text = f"""<robot name="{spec.name}">
  <link name="{spec.name}">
    <contact><lateral_friction value="1.0"/><rolling_friction value="0.0"/><inertia_scaling value="3.0"/>
      <contact_cfm value="0.0"/><contact_erp value="1.0"/></contact>
    <inertial><origin rpy="0 0 0" xyz="0 0 0"/><mass value="0.1"/>
      <inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="0"/></inertial>
    <visual><origin rpy="0 0 0" xyz="0 0 0"/><geometry><mesh filename="{obj}" scale="{s} {s} {s}"/></geometry>
      <material name="white"><color rgba="1 1 1 1"/></material></visual>
    <collision><origin rpy="0 0 0" xyz="0 0 0"/><geometry><mesh filename="{mesh}" scale="{s} {s} {s}"/></geometry>
    </collision>
  </link>
</robot>
"""
    _atomic_write(urdf, text.encode())
    return urdf, png
