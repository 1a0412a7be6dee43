"""A grasp-success critic over the depth planner's candidates, trained on the collector's own outcomes.

Self-supervised: every candidate of :func:`~g2v_sb3.instance.depth_grasp.grasp_candidates` is tried in seeded
training bins (each try from the same bin made afresh), and whether the gripper held something afterwards is its
label. No simulation truth is read at decision time: the critic sees the heightmap around the grasp in the
gripper's frame (:func:`~g2v_sb3.instance.depth_grasp.grasp_crop`) and a few numbers about the segment it comes
from, and gives the probability that the grasp holds. :func:`ranked_candidates` puts a bin's candidates best first.

Example:
    >>> import numpy as np
    >>> critic = GraspCritic()
    >>> crops, scalars = np.zeros((2, CROP, CROP), np.float32), np.zeros((2, N_SCALARS), np.float32)
    >>> critic.probabilities(crops, scalars).shape
    (2,)
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from g2v_envs.cameras import CameraCalibration
from g2v_sb3.instance.depth_grasp import (
    CROP,
    KINDS,
    Candidate,
    DepthPoints,
    depth_points,
    grasp_candidates,
    grasp_crop,
    height_map,
)
from g2v_sb3.weights import weight_path

#: Heights are fed in units of this many metres.
HEIGHT_UNIT = 0.05
#: The per-candidate numbers besides the crop (:func:`candidate_scalars`).
N_SCALARS = len(KINDS) + 6
#: The critic shipped with the package (trained by ``python -m g2v_sb3.instance.grasp_critic``).
SHIPPED = weight_path("grasp_critic_64")


def candidate_scalars(candidate: Candidate, n_candidates: int) -> np.ndarray:
    """The numbers a critic reads besides the crop, each scaled to about 0-1: the candidate's kind (one-hot), the
    segment's pixels, top height, width, length and clearance, and how many candidates the bin has.
    """
    s = candidate.segment
    kind = np.zeros(len(KINDS), np.float32)
    kind[candidate.kind] = 1.0
    rest = [s.n_pixels / 100.0, s.top / HEIGHT_UNIT, s.width / 0.1, s.length / 0.1, min(s.clearance, 0.05) / 0.05,
            n_candidates / 30.0]
    return np.concatenate([kind, np.asarray(rest, np.float32)])


def bin_inputs(depth: np.ndarray, calibration: CameraCalibration, workspace: tuple[np.ndarray, np.ndarray],
               scene: DepthPoints | None = None) -> tuple[list[Candidate], np.ndarray, np.ndarray]:
    """A bin's candidates and the critic's inputs for them: ``(candidates, crops (N, CROP, CROP), scalars (N,
    N_SCALARS))``, heights in :data:`HEIGHT_UNIT`. ``scene``: ``depth``'s
    :func:`~g2v_sb3.instance.depth_grasp.depth_points`, where the caller already made them (else made here, once).
    """
    scene = scene if scene is not None else depth_points(depth, calibration)
    candidates = grasp_candidates(depth, calibration, workspace, scene=scene)
    heights, origin = height_map(scene.points, workspace, floor=scene.floor)
    crops = np.zeros((len(candidates), CROP, CROP), np.float32)
    scalars = np.zeros((len(candidates), N_SCALARS), np.float32)
    for i, c in enumerate(candidates):
        crops[i] = grasp_crop(heights, origin, c.plan) / HEIGHT_UNIT
        scalars[i] = candidate_scalars(c, len(candidates))
    return candidates, crops, scalars


#: The perturbations of :func:`perturbed_inputs`: yaw turns (radians), and shifts (metres) across and along the
#: fingers.
TURNS = (-0.4, -0.2, 0.2, 0.4)
SHIFTS = (-0.008, 0.008)


def perturbed_inputs(depth: np.ndarray, calibration: CameraCalibration, workspace: tuple[np.ndarray, np.ndarray],
                     parents: list[Candidate], n_candidates: int, scene: DepthPoints | None = None
                     ) -> tuple[list[Candidate], np.ndarray, np.ndarray]:
    """Denser candidates on the objects of ``parents``: each parent turned by :data:`TURNS` and shifted by
    :data:`SHIFTS` across and along its fingers (``len(TURNS) + 2 * len(SHIFTS)`` a parent, in that order, each
    with its parent's segment and kind), and the critic's inputs for them, as :func:`bin_inputs` gives them
    (``n_candidates``: the bin's count of ordinary candidates, a scalar the critic reads).
    """
    scene = scene if scene is not None else depth_points(depth, calibration)
    heights, origin = height_map(scene.points, workspace, floor=scene.floor)
    out: list[Candidate] = []
    for c in parents:
        p = c.plan
        close = np.array([np.cos(-p.yaw), np.sin(-p.yaw)])
        face = np.array([-close[1], close[0]])
        plans = [replace(p, yaw=float((p.yaw + t + np.pi / 2) % np.pi - np.pi / 2)) for t in TURNS]
        plans += [replace(p, x=float(p.x + d * v[0]), y=float(p.y + d * v[1])) for v in (close, face) for d in SHIFTS]
        out += [Candidate(c.segment, q, c.kind) for q in plans]
    crops = np.zeros((len(out), CROP, CROP), np.float32)
    scalars = np.zeros((len(out), N_SCALARS), np.float32)
    for i, c in enumerate(out):
        crops[i] = grasp_crop(heights, origin, c.plan) / HEIGHT_UNIT
        scalars[i] = candidate_scalars(c, n_candidates)
    return out, crops, scalars


class GraspCritic(nn.Module):
    """A small CNN over the crop, its features joined with the scalars, one logit out (the grasp holds)."""

    def __init__(self, width: int = 16) -> None:
        super().__init__()
        self.conv = nn.Sequential(
            nn.Conv2d(2, width, 3, padding=1), nn.ReLU(), nn.MaxPool2d(2),  # 12 x 12
            nn.Conv2d(width, 2 * width, 3, padding=1), nn.ReLU(), nn.MaxPool2d(2),  # 6 x 6
            nn.Conv2d(2 * width, width, 3, padding=1), nn.ReLU(), nn.Flatten())  # where things are matters
        n = width * (CROP // 4) ** 2
        self.head = nn.Sequential(nn.Linear(n + N_SCALARS, 64), nn.ReLU(), nn.Linear(64, 1))

    def forward(self, crops: torch.Tensor, scalars: torch.Tensor) -> torch.Tensor:
        """Logits ``(N,)`` of ``(N, CROP, CROP)`` crops and ``(N, N_SCALARS)`` scalars."""
        # Two channels: the heights, and the heights relative to the surface under the grasp centre.
        c = CROP // 2
        centre = crops[:, c - 1:c + 1, c - 1:c + 1].amax(dim=(1, 2), keepdim=True)
        x = torch.stack([crops, crops - centre], dim=1)
        return self.head(torch.cat([self.conv(x), scalars], dim=1)).squeeze(1)

    @torch.no_grad()
    def probabilities(self, crops: np.ndarray, scalars: np.ndarray) -> np.ndarray:
        """``(N,)`` probabilities that each grasp holds, the average over the crop's four mirror images (the
        gripper's fingers are alike, and so are their two faces).
        """
        self.eval()
        x, s = torch.as_tensor(crops, dtype=torch.float32), torch.as_tensor(scalars, dtype=torch.float32)
        a, b, c, d = (self(torch.flip(x, dims) if dims else x, s) for dims in ((), (1,), (2,), (1, 2)))
        return torch.sigmoid((a + b + c + d) / 4).numpy()  # summed in this order: the shipped figures' arithmetic


@dataclass(frozen=True)
class TrainResult:
    """What :func:`train_critic` did: the loss per epoch on the training and the held-out candidates."""

    train_loss: list[float]
    val_loss: list[float]


def train_critic(crops: np.ndarray, scalars: np.ndarray, held: np.ndarray, *, val: tuple[np.ndarray, ...] = (),
                 epochs: int = 30, lr: float = 2e-3, weight_decay: float = 1e-4, batch: int = 128,
                 seed: int = 0, width: int = 16) -> tuple[GraspCritic, TrainResult]:
    """Fit a :class:`GraspCritic` by binary cross-entropy, each batch mirrored at random.

    Args:
        crops: ``(N, CROP, CROP)`` heights (:data:`HEIGHT_UNIT`).
        scalars: ``(N, N_SCALARS)``.
        held: ``(N,)``, 1 where the grasp held something.
        val: optional held-out ``(crops, scalars, held)`` whose loss is reported each epoch.
        epochs: passes over the data.
        lr: AdamW's learning rate (cosine-annealed to 0).
        weight_decay: AdamW's.
        batch: candidates a step.
        seed: of the initial weights, the order and the mirroring.
        width: of the network (:class:`GraspCritic`).
    """
    if not (len(crops) == len(scalars) == len(held)) or len(crops) < 2:
        raise ValueError(f"crops, scalars, held of lengths {len(crops)}, {len(scalars)}, {len(held)}: expected "
                         "equal lengths of at least 2")
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    critic = GraspCritic(width)
    opt = torch.optim.AdamW(critic.parameters(), lr=lr, weight_decay=weight_decay)
    x, s = torch.as_tensor(crops, dtype=torch.float32), torch.as_tensor(scalars, dtype=torch.float32)
    y = torch.as_tensor(np.asarray(held, dtype=np.float32))
    loss_fn = nn.BCEWithLogitsLoss()
    result = TrainResult([], [])
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, epochs)
    for _ in range(epochs):
        critic.train()
        order = torch.as_tensor(rng.permutation(len(x)))
        total = 0.0
        for k in range(0, len(x), batch):
            idx = order[k:k + batch]
            xb = x[idx]
            if rng.random() < 0.5:
                xb = torch.flip(xb, (1,))
            if rng.random() < 0.5:
                xb = torch.flip(xb, (2,))
            loss = loss_fn(critic(xb, s[idx]), y[idx])
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += float(loss.detach()) * len(idx)
        sched.step()
        result.train_loss.append(total / len(x))
        if val:
            p = np.clip(critic.probabilities(val[0], val[1]), 1e-6, 1 - 1e-6)
            v = np.asarray(val[2], dtype=np.float64)
            result.val_loss.append(float(-np.mean(v * np.log(p) + (1 - v) * np.log(1 - p))))
    return critic, result


def ranked_candidates(depth: np.ndarray, calibration: CameraCalibration, workspace: tuple[np.ndarray, np.ndarray],
                      critic: GraspCritic) -> list[tuple[Candidate, float]]:
    """A bin's candidates with the critic's probability that each holds, best first."""
    candidates, crops, scalars = bin_inputs(depth, calibration, workspace)
    if not candidates:
        return []
    p = critic.probabilities(crops, scalars)
    order = np.argsort(-p, kind="stable")
    return [(candidates[i], float(p[i])) for i in order]


def collect_outcomes(split: str, seeds: range, n_objects: int = 6, image_size: int = 64) -> dict[str, np.ndarray]:
    """The critic's training data, self-supervised: every candidate of every seeded bin of ``split``, tried from
    the bin made afresh, and whether it held something.

    Returns:
        ``depth`` ``(B, H, W)`` float32, ``bin_seed`` ``(B,)``, ``intrinsics`` and ``camera_from_world`` per bin,
        the ``workspace``; per candidate ``bin`` (index into the
        bins), ``kind``, ``plan`` ``(x, y, yaw)`` and ``held``. :func:`training_arrays` turns them into a critic's
        inputs.
    """
    import gymnasium as gym

    import g2v_envs  # noqa: F401  (registers the ids)

    env = gym.make("g2v/KukaBinGrasp-v0", object_split=split, n_objects=n_objects, image_size=image_size,
                   control="pose", depth=True)
    base: Any = env.unwrapped
    depths, cams, rows = [], [], []
    try:
        for b, seed in enumerate(seeds):
            _, info = env.reset(seed=seed)
            depths.append(np.asarray(info["scene_depth"], np.float32))
            cal = info["scene_calibration"]
            cams.append((cal.intrinsics, cal.camera_from_world))
            for i, c in enumerate(grasp_candidates(info["scene_depth"], info["scene_calibration"],
                                                   base.pose_workspace)):
                if i:
                    env.reset(seed=seed)
                held = env.step(base.pose_action(c.plan.x, c.plan.y, c.plan.yaw))[4]["grasp_success"]
                rows.append((b, c.kind, c.plan.x, c.plan.y, c.plan.yaw, bool(held)))
    finally:
        env.close()
    r = np.asarray(rows, dtype=np.float64).reshape(-1, 6)
    return {"depth": np.asarray(depths), "bin_seed": np.asarray(list(seeds)), "bin": r[:, 0].astype(np.int64),
            "kind": r[:, 1].astype(np.int64), "plan": r[:, 2:5], "held": r[:, 5].astype(bool),
            "intrinsics": np.asarray([k for k, _ in cams]), "camera_from_world": np.asarray([e for _, e in cams]),
            "workspace": np.asarray(base.pose_workspace)}


def training_arrays(data: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(crops, scalars, held)`` for :func:`train_critic` from :func:`collect_outcomes`' data: each bin's
    candidates made again from its depth image (they are a function of it), checked against the ones tried.
    """
    crops, scalars = [], []
    workspace = (data["workspace"][0], data["workspace"][1])
    for b in range(len(data["depth"])):
        cal = CameraCalibration(data["intrinsics"][b], data["camera_from_world"][b], data["depth"].shape[2],
                                data["depth"].shape[1])
        candidates, c, sc = bin_inputs(data["depth"][b], cal, workspace)
        tried = data["plan"][data["bin"] == b]
        made = np.asarray([[k.plan.x, k.plan.y, k.plan.yaw] for k in candidates]).reshape(-1, 3)
        if made.shape != tried.shape or not np.allclose(made, tried, atol=1e-3):
            raise ValueError(f"bin {b} (seed {data['bin_seed'][b]}): its {len(made)} candidates are not the "
                             f"{len(tried)} tried; was the data made by another planner?")
        crops.append(c)
        scalars.append(sc)
    return np.concatenate(crops), np.concatenate(scalars), data["held"].astype(np.float32)


def save_critic(critic: GraspCritic, path: str | Path, meta: dict[str, Any] | None = None) -> None:
    """Write the critic's weights, width and ``meta`` (how it was trained) to ``path``."""
    width = critic.conv[0].out_channels
    torch.save({"state_dict": critic.state_dict(), "width": width, "meta": meta or {}}, Path(path))


def load_critic(path: str | Path = SHIPPED) -> GraspCritic:
    """A critic written by :func:`save_critic` (default: the shipped one)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no grasp critic at {path}: train one with `python -m g2v_sb3.instance.grasp_critic`")
    blob = torch.load(path, map_location="cpu", weights_only=True)
    critic = GraspCritic(int(blob["width"]))
    critic.load_state_dict(blob["state_dict"])
    critic.eval()
    return critic


def main(argv: list[str] | None = None) -> None:
    """``python -m g2v_sb3.instance.grasp_critic``: collect outcomes in training bins (resumable, a file per chunk
    of bins), train a critic on them and save it.
    """
    import argparse
    import time

    p = argparse.ArgumentParser(description="Train the grasp-success critic on the collector's own outcomes.")
    p.add_argument("--data", type=Path, default=Path("out/grasp_critic"), help="folder of the outcome chunks")
    p.add_argument("--bins", type=int, default=400, help="training bins (default: 400, ~11k tried grasps)")
    p.add_argument("--seed", type=int, default=20000, help="first bin seed (default: 20000)")
    p.add_argument("--chunk", type=int, default=50, help="bins a chunk file (default: 50)")
    p.add_argument("--split", default="train", help="object split of the bins (default: train, the seen objects)")
    p.add_argument("--epochs", type=int, default=30)
    p.add_argument("--out", type=Path, default=SHIPPED, help=f"the critic (default: {SHIPPED})")
    args = p.parse_args(argv)
    if args.bins < 1 or args.chunk < 1:
        p.error(f"--bins={args.bins}, --chunk={args.chunk}: expected positive integers")
    args.data.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    chunks = []
    for start in range(args.seed, args.seed + args.bins, args.chunk):
        seeds = range(start, min(start + args.chunk, args.seed + args.bins))
        path = args.data / f"{args.split}_{seeds.start}_{seeds.stop}.npz"
        if not path.exists():  # written whole, after its bins: a killed run resumes at the chunk it was in
            data = collect_outcomes(args.split, seeds)
            tmp = path.with_suffix(".tmp.npz")
            np.savez_compressed(tmp, **data)  # type: ignore[arg-type]
            tmp.replace(path)
            print(f"{path}: {len(data['held'])} grasps, {100 * data['held'].mean():.1f} % held", flush=True)
        chunks.append(dict(np.load(path)))
    collect_s = time.perf_counter() - t0
    arrays = [training_arrays(c) for c in chunks]
    crops, scalars, held = (np.concatenate([a[k] for a in arrays]) for k in range(3))
    t1 = time.perf_counter()
    critic, result = train_critic(crops, scalars, held, epochs=args.epochs)
    meta = {"split": args.split, "bins": args.bins, "first_seed": args.seed, "grasps": len(held),
            "held": float(held.mean()), "epochs": args.epochs, "train_loss": result.train_loss,
            "collect_s": collect_s, "train_s": time.perf_counter() - t1}
    save_critic(critic, args.out, meta)
    print(f"{args.out}: trained on {len(held)} grasps of {args.bins} bins ({100 * held.mean():.1f} % held), final "
          f"loss {result.train_loss[-1]:.3f}, {meta['train_s']:.0f} s")


__all__ = ["HEIGHT_UNIT", "N_SCALARS", "SHIPPED", "GraspCritic", "TrainResult", "bin_inputs", "candidate_scalars",
           "collect_outcomes", "load_critic", "ranked_candidates", "save_critic", "train_critic",
           "training_arrays"]

if __name__ == "__main__":
    main()
