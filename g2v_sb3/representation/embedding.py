"""The grasp2vec model: a scene tower phi_s (shared by the pre- and post-grasp scenes) and an outcome tower phi_o.

Each tower is a ResNet trunk (:mod:`g2v_sb3.representation.resnet`) followed by a ReLU, which gives the spatial map
``phi_spatial`` (``[B, D, h, w]``, non-negative), and a global mean pool, which gives the embedding (``[B, D]``,
non-negative, not normalised). Images go in as uint8 ``[B, H, W, 3]`` arrays or tensors (as the envs and the
datasets hold them) or as float ``[B, 3, H, W]`` tensors in [0, 1] (as SB3 hands them to a policy).

Example:
    >>> import numpy as np
    >>> model = Grasp2Vec().eval()
    >>> scenes = np.zeros((2, 64, 64, 3), np.uint8)
    >>> model.embed_scene(scenes).shape, model.heatmap(scenes[:1], scenes[:1]).shape
    (torch.Size([2, 128]), torch.Size([1, 16, 16]))
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from g2v_sb3.representation.resnet import CONFIGS, SMALL, SMALL_STRIDE2, ResNetConfig, ResNetTrunk
from g2v_sb3.weights import existing_weight_path, weight_path

#: Checkpoint format tag and version; :meth:`Grasp2Vec.load` refuses anything else.
CHECKPOINT_FORMAT = "g2v-grasp2vec"
CHECKPOINT_VERSION = 1
#: Every named checkpoint (``Grasp2Vec.pretrained(name=...)``), so that earlier weights stay loadable for
#: comparison: ``paper44_*`` were trained on the paper object set's 44 training objects (the paper-faithful models);
#: ``mixloc32k_64`` (the 64 px default) is ``paper44_64`` fine-tuned with the label-free localisation term on 16k
#: paper-set and 14k procedural triplets for 32,000 steps (docs/embedding.md has the figures). ``diverse_64``,
#: ``mixloc_64`` and ``mixloc16k_64`` left the wheel in 1.0.0 (:mod:`g2v_sb3.weights`): a checkout loads them from
#: ``archive/weights/``.
PRETRAINED_NAMES = {name: weight_path(name) for name in
                    ("paper44_64", "paper44_96", "diverse_64", "mixloc_64", "mixloc16k_64", "mixloc32k_64")}
#: The side of the scene images each shipped checkpoint reads.
PRETRAINED_IMAGE_SIZES = {name: int(name.rsplit("_", 1)[1]) for name in PRETRAINED_NAMES}
#: What ``Grasp2Vec.pretrained(image_size=...)`` loads for each scene size (made by the commands in the README).
DEFAULT_EMBEDDINGS = {64: "mixloc32k_64", 96: "paper44_96"}
#: The embedding that anything saved before files named theirs was made with (a policy file, an Algorithm 1 run):
#: the defaults until 2026-12-24.
LEGACY_EMBEDDINGS = {64: "paper44_64", 96: "paper44_96"}
#: The default shipped weights by the side of the scene images they read.
PRETRAINED_PATHS = {size: PRETRAINED_NAMES[name] for size, name in DEFAULT_EMBEDDINGS.items()}
#: The weights for the envs' default 64 px scenes (``Grasp2Vec.pretrained()``).
PRETRAINED_PATH = PRETRAINED_PATHS[64]


def check_embedding_name(name: object, image_size: int | None = None) -> str:
    """``name`` if it names a shipped checkpoint (reading ``image_size`` px scenes, where given).

    Raises:
        ValueError: an unknown name, or one whose weights read another scene size.
    """
    if not isinstance(name, str) or name not in PRETRAINED_NAMES:
        raise ValueError(f"embedding={name!r}: the shipped weights are {sorted(PRETRAINED_NAMES)}")
    if image_size is not None and PRETRAINED_IMAGE_SIZES[name] != image_size:
        raise ValueError(f"embedding={name!r} reads {PRETRAINED_IMAGE_SIZES[name]} px scenes, not "
                         f"image_size={image_size}: expected one of "
                         f"{sorted(n for n, s in PRETRAINED_IMAGE_SIZES.items() if s == image_size)}")
    return name

ImageBatch = np.ndarray | torch.Tensor


class CheckpointError(ValueError):
    """A file that is not a grasp2vec checkpoint, or one this version cannot read."""


@dataclass(frozen=True)
class Grasp2VecConfig:
    """The architecture of both towers.

    Attributes:
        scene: the scene tower's trunk.
        outcome: the outcome tower's trunk (same output channels as ``scene``).
        image_size: the scene image side the model was trained on (informative; the towers are fully
            convolutional).
        outcome_size: the outcome image side it was trained on.
    """

    scene: ResNetConfig = SMALL
    outcome: ResNetConfig = SMALL
    image_size: int = 64
    outcome_size: int = 64

    @classmethod
    def named(cls, arch: str, image_size: int = 64, outcome_size: int | None = None) -> Grasp2VecConfig:
        """The towers of architecture ``arch``: ``"small"``, ``"resnet50"`` (both towers alike) or ``"small-s2"``
        (a stride-2 ``small`` scene tower, a stride-4 one for outcomes: only scene maps are read spatially).
        """
        if arch == "small-s2":
            return cls(SMALL_STRIDE2, SMALL, image_size, outcome_size or image_size)
        if arch not in CONFIGS:
            raise ValueError(f"arch={arch!r}: expected one of {sorted([*CONFIGS, 'small-s2'])}")
        return cls(CONFIGS[arch], CONFIGS[arch], image_size, outcome_size or image_size)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-able form."""
        return {"scene": self.scene.to_dict(), "outcome": self.outcome.to_dict(), "image_size": self.image_size,
                "outcome_size": self.outcome_size}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Grasp2VecConfig:
        """The inverse of :meth:`to_dict`."""
        return cls(ResNetConfig.from_dict(d["scene"]), ResNetConfig.from_dict(d["outcome"]), int(d["image_size"]),
                   int(d["outcome_size"]))


class Embeddings(NamedTuple):
    """The three embeddings of a batch of grasp triplets, each ``[B, D]``."""

    pregrasp: torch.Tensor
    postgrasp: torch.Tensor
    outcome: torch.Tensor


@dataclass
class CheckpointMeta:
    """What a checkpoint records besides the weights."""

    config: Grasp2VecConfig
    #: training summary (steps, wall time, data, seed, ...): free-form JSON
    training: dict[str, Any] = field(default_factory=dict)


def to_float_images(images: ImageBatch, device: torch.device | None = None) -> torch.Tensor:
    """Images as a float ``[B, 3, H, W]`` tensor in [0, 1] (channels-last memory).

    Args:
        images: uint8 ``[B, H, W, 3]`` or ``[H, W, 3]`` (array or tensor), or float ``[B, 3, H, W]`` in [0, 1].
        device: where the result goes.

    Raises:
        ValueError: any other shape or dtype.
    """
    if isinstance(images, np.ndarray):
        if images.dtype != np.uint8:
            raise ValueError(f"a numpy image batch of dtype {images.dtype}: expected uint8 [B, H, W, 3]")
        images = torch.from_numpy(np.ascontiguousarray(images))
    if images.dtype == torch.uint8:
        if images.ndim == 3:
            images = images[None]
        if images.ndim != 4 or images.shape[-1] != 3:
            raise ValueError(f"a uint8 image batch of shape {tuple(images.shape)}: expected [B, H, W, 3]")
        x = images.to(device).permute(0, 3, 1, 2).float().div_(255.0)
    elif images.is_floating_point():
        if images.ndim != 4 or images.shape[1] != 3:
            raise ValueError(f"a float image batch of shape {tuple(images.shape)}: expected [B, 3, H, W] in [0, 1]")
        x = images.to(device)
    else:
        raise ValueError(f"an image batch of dtype {images.dtype}: expected uint8 [B, H, W, 3] or float [B, 3, H, W]")
    return x.contiguous(memory_format=torch.channels_last)


class Grasp2Vec(nn.Module):
    """Scene and outcome embeddings learned from grasps (Jang et al. 2018).

    Args:
        config: the towers' architecture (default: the CPU-sized ``small`` towers for 64 px images); or pass
            ``Grasp2VecConfig.named("resnet50")`` for the paper's ResNet-50 v2 blocks 1-3.
    """

    def __init__(self, config: Grasp2VecConfig | None = None) -> None:
        super().__init__()
        self.config = config or Grasp2VecConfig()
        if self.config.scene.out_channels != self.config.outcome.out_channels:
            raise ValueError(f"scene tower of {self.config.scene.out_channels} channels and outcome tower of "
                             f"{self.config.outcome.out_channels}: expected equal embedding sizes")
        self.scene_tower = ResNetTrunk(self.config.scene)
        self.outcome_tower = ResNetTrunk(self.config.outcome)
        self.to(memory_format=torch.channels_last)  # type: ignore[call-overload]

    @property
    def embedding_dim(self) -> int:
        """D, the size of every embedding."""
        return self.config.scene.out_channels

    @property
    def device(self) -> torch.device:
        """Where the weights are."""
        return next(self.parameters()).device

    # -- towers ------------------------------------------------------------------------------------------------
    def scene_spatial(self, scenes: ImageBatch) -> torch.Tensor:
        """``phi_spatial``: the scene tower's ReLU feature map ``[B, D, h, w]``."""
        return torch.relu(self.scene_tower(to_float_images(scenes, self.device)))

    def outcome_spatial(self, outcomes: ImageBatch) -> torch.Tensor:
        """The outcome tower's ReLU feature map ``[B, D, h, w]``."""
        return torch.relu(self.outcome_tower(to_float_images(outcomes, self.device)))

    def embed_scene(self, scenes: ImageBatch) -> torch.Tensor:
        """``phi_s``: ``[B, D]`` scene embeddings (mean of :meth:`scene_spatial`)."""
        return self.scene_spatial(scenes).mean(dim=(2, 3))

    def embed_outcome(self, outcomes: ImageBatch) -> torch.Tensor:
        """``phi_o``: ``[B, D]`` outcome embeddings."""
        return self.outcome_spatial(outcomes).mean(dim=(2, 3))

    def forward(self, pregrasp: ImageBatch, postgrasp: ImageBatch, outcome: ImageBatch) -> Embeddings:
        """Embed a batch of triplets; pre and post share one pass (batch-norm statistics over both, as the authors'
        code has it).
        """
        pre = to_float_images(pregrasp, self.device)
        post = to_float_images(postgrasp, self.device)
        scenes = self.embed_scene(torch.cat([pre, post]))
        n = pre.shape[0]
        return Embeddings(scenes[:n], scenes[n:], self.embed_outcome(outcome))

    # -- localisation ------------------------------------------------------------------------------------------
    def heatmap(self, outcome: ImageBatch, scene: ImageBatch) -> torch.Tensor:
        """``phi_o(outcome) . phi_spatial(scene)`` per cell: ``[B, h, w]`` raw dot products (outcome i against
        scene i).
        """
        query = self.embed_outcome(outcome)  # [B, D]
        spatial = self.scene_spatial(scene)  # [B, D, h, w]
        if query.shape[0] != spatial.shape[0]:
            raise ValueError(f"{query.shape[0]} outcomes and {spatial.shape[0]} scenes: expected one outcome a scene")
        return torch.einsum("bd,bdhw->bhw", query, spatial)

    def locate(self, outcome: ImageBatch, scene: ImageBatch) -> np.ndarray:
        """Where in each scene the outcome's object is: ``[B, 2]`` (row, column) pixels of the heatmap's argmax
        (see :func:`heatmap_argmax`).
        """
        x = to_float_images(scene, self.device)
        return heatmap_argmax(self.heatmap(outcome, x), (x.shape[2], x.shape[3]), self.config.scene.stride)

    # -- checkpoints -------------------------------------------------------------------------------------------
    def save(self, path: str | Path, training: dict[str, Any] | None = None) -> Path:
        """Write the weights, the architecture and a training summary to ``path`` (a ``.pt`` file)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        state = {k: v.detach().cpu().contiguous() for k, v in self.state_dict().items()}
        blob = {"format": CHECKPOINT_FORMAT, "version": CHECKPOINT_VERSION, "config": self.config.to_dict(),
                "training": json.loads(json.dumps(training or {})), "state_dict": state}
        tmp = path.with_suffix(path.suffix + ".tmp")
        torch.save(blob, tmp)
        tmp.replace(path)  # a crash mid-write never leaves a truncated checkpoint under the real name
        return path

    @classmethod
    def load(cls, path: str | Path, map_location: str | torch.device = "cpu") -> Grasp2Vec:
        """A model from a file written by :meth:`save` (in eval mode).

        Raises:
            FileNotFoundError: no such file.
            CheckpointError: not a grasp2vec checkpoint, a newer version, or weights that do not fit.
        """
        model, _ = cls.load_with_meta(path, map_location)
        return model

    @classmethod
    def load_with_meta(cls, path: str | Path, map_location: str | torch.device = "cpu"
                       ) -> tuple[Grasp2Vec, CheckpointMeta]:
        """:meth:`load`, and the checkpoint's architecture and training summary."""
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"no grasp2vec checkpoint at {path}: expected a file written by Grasp2Vec.save "
                                    "or g2v-train-embedding --out")
        try:
            blob = torch.load(path, map_location=map_location, weights_only=True)
        except Exception as e:  # torch raises several types for a foreign or truncated file
            raise CheckpointError(f"{path} is not a readable torch checkpoint ({type(e).__name__}: {e})") from e
        if not isinstance(blob, dict) or blob.get("format") != CHECKPOINT_FORMAT:
            raise CheckpointError(f"{path} is not a grasp2vec checkpoint: expected format {CHECKPOINT_FORMAT!r}")
        if int(blob.get("version", -1)) > CHECKPOINT_VERSION:
            raise CheckpointError(f"{path} is checkpoint version {blob['version']}: this package reads up to "
                                  f"{CHECKPOINT_VERSION}; upgrade grasp2vec-gym")
        try:
            config = Grasp2VecConfig.from_dict(blob["config"])
            model = cls(config)
            model.load_state_dict(blob["state_dict"])
        except (KeyError, TypeError, RuntimeError, ValueError) as e:
            raise CheckpointError(f"{path}: its weights do not fit its recorded architecture ({e})") from e
        return model.eval(), CheckpointMeta(config, dict(blob.get("training", {})))

    @classmethod
    def pretrained(cls, map_location: str | torch.device = "cpu", image_size: int = 64,
                   name: str | None = None) -> Grasp2Vec:
        """The weights shipped with the package for ``image_size`` px scenes (:data:`DEFAULT_EMBEDDINGS`; 64 px
        outcomes either way): for 64 px, the envs' default, ``mixloc32k_64`` (the ``small`` towers trained on the
        paper object set's training split, then fine-tuned with the label-free localisation term on it and the
        procedural set's); for 96 px, ``paper44_96`` (the paper set only). See docs/embedding.md for the commands,
        training times and figures.

        Args:
            map_location: where the weights go.
            image_size: the scene size whose default weights to load.
            name: a shipped checkpoint by name instead (:data:`PRETRAINED_NAMES`); its scene size wins.

        Raises:
            ValueError: no weights ship for that image size or name.
            g2v_sb3.weights.ArchivedWeightsError: weights that left the wheel in 1.0.0, outside a checkout.
        """
        if name is None:
            if image_size not in DEFAULT_EMBEDDINGS:
                raise ValueError(f"image_size {image_size!r}: weights ship for scene images of "
                                 f"{' or '.join(map(str, sorted(DEFAULT_EMBEDDINGS)))} px")
            name = DEFAULT_EMBEDDINGS[image_size]
        elif name not in PRETRAINED_NAMES:
            raise ValueError(f"name={name!r}: the shipped weights are {sorted(PRETRAINED_NAMES)}")
        model = cls.load(existing_weight_path(name), map_location)
        model.pretrained_name = name
        return model

    #: The shipped checkpoint's name where :meth:`pretrained` made the model (None otherwise): what a policy file
    #: records so that loading it pairs the critic with the embedding it was trained on.
    pretrained_name: str | None = None


def upsample_heatmap(heatmap: torch.Tensor, image_size: tuple[int, int], stride: int | None = None) -> torch.Tensor:
    """Heatmaps on the image's pixel grid: ``[B, H, W]``.

    Every convolution of the towers pads by half its kernel, so cell ``(i, j)`` of a stride-``s`` map is centred
    on pixel ``(s * i, s * j)`` (not on the middle of the ``s x s`` block it covers: that reading puts every
    argmax ``(s - 1) / 2`` px too far down and right, 1.5 px at stride 4, which halved localisation on small
    objects). Pixels between cell centres are interpolated bicubically (so a peak can fall between two cells);
    pixels past the last centre repeat the last row or column.

    Args:
        heatmap: ``[B, h, w]``.
        image_size: (H, W) of the images the heatmaps were computed on.
        stride: the map's stride in pixels; None: ``round(H / h)``.

    Raises:
        ValueError: not a ``[B, h, w]`` map, or a map that does not fit the image at that stride.
    """
    if heatmap.ndim != 3:
        raise ValueError(f"heatmap of shape {tuple(heatmap.shape)}: expected [B, h, w]")
    (_, h, w), (height, width) = heatmap.shape, image_size
    s = stride if stride is not None else max(1, round(height / h))
    span_h, span_w = (h - 1) * s + 1, (w - 1) * s + 1
    if span_h > height or span_w > width or h * s < height or w * s < width:
        raise ValueError(f"a {h} x {w} heatmap at stride {s} does not cover a {height} x {width} image")
    x = heatmap[:, None].float()
    if h > 1 and w > 1:
        x = F.interpolate(x, size=(span_h, span_w), mode="bicubic", align_corners=True)
    else:
        x = F.interpolate(x, size=(span_h, span_w), mode="nearest")
    return F.pad(x, (0, width - span_w, 0, height - span_h), mode="replicate")[:, 0]


def heatmap_argmax(heatmap: torch.Tensor, image_size: tuple[int, int], stride: int | None = None) -> np.ndarray:
    """The pixel of each heatmap's maximum on the image grid (:func:`upsample_heatmap`).

    Args:
        heatmap: ``[B, h, w]``.
        image_size: (H, W) of the images the heatmaps were computed on.
        stride: the map's stride in pixels; None: ``round(H / h)``.

    Returns:
        ``[B, 2]`` int64 (row, column).
    """
    up = upsample_heatmap(heatmap, image_size, stride)
    flat = up.flatten(1).argmax(1).cpu().numpy()
    return np.stack([flat // image_size[1], flat % image_size[1]], axis=1).astype(np.int64)


def cosine_similarity(a: torch.Tensor, b: torch.Tensor, eps: float = 1e-8) -> torch.Tensor:
    """Row-wise cosine similarity of two ``[B, D]`` batches (0 where either is the zero vector)."""
    return (a * b).sum(1) / (a.norm(dim=1) * b.norm(dim=1)).clamp_min(eps)


__all__ = ["PRETRAINED_NAMES", "PRETRAINED_PATH", "PRETRAINED_PATHS", "CheckpointError", "Embeddings", "Grasp2Vec",
           "Grasp2VecConfig", "cosine_similarity", "heatmap_argmax", "to_float_images", "upsample_heatmap"]
