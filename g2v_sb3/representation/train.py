"""Training of the grasp2vec embedding (``g2v-train-embedding``).

Reads a triplet collection into memory, holds out a fraction of its bins for validation, and minimises the
symmetric n-pairs loss with Adam on random batches of augmented triplets. Writes a checkpoint of the model and the
optimiser every ``checkpoint_every`` steps (``OUT.resume.pt``; a rerun with ``--resume`` goes on from it, drawing the
same batches as an uninterrupted run would; a rerun without it refuses to overwrite that checkpoint, the model or its
summary unless told ``--overwrite``, and a resume whose settings differ from the checkpoint's is refused, every
difference listed), TensorBoard scalars (loss, its parts, images/s, validation retrieval),
and the final model to ``OUT``.

Example:
    ``g2v-train-embedding --data out/data/train --out out/grasp2vec.pt --steps 8000``
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import torch

from g2v_sb3.checks import check_finite, check_non_negative_int, check_positive_int
from g2v_sb3.representation.embedding import Grasp2Vec, Grasp2VecConfig, to_float_images
from g2v_sb3.representation.losses import (
    LOCALISATION_TEMPERATURE,
    REG_LAMBDA,
    grasp2vec_loss_terms,
    localisation_loss,
)
from g2v_sb3.representation.metrics import embed_triplets, retrieval_accuracy
from g2v_sb3.representation.triplets import Triplets, augment_triplets, load_triplets, split_by_bin
from g2v_sb3.runfiles import RunFileError, check_no_clobber, check_same_settings, load_checkpoint

#: Settings a resume may change: where the files go and how the run is watched, and when it stops (``steps``
#: only under the constant rate: the cosine schedule is drawn over ``steps``). Every other setting changes the run.
RESUMABLE_CHANGES = ("out", "log_dir", "progress", "threads", "time_limit_s", "val_every", "checkpoint_every")
ARCHS = ("small", "small-s2", "resnet50")


@dataclass(frozen=True)
class TrainConfig:
    """Settings of a training run (the defaults are the paper's where it gives them).

    Attributes:
        data: collection folders (``g2v-collect --out``); only their ``train`` split is used.
        out: the final model's path; ``OUT.resume.pt`` holds the resumable checkpoint, ``OUT.json`` the summary.
        arch: ``"small"`` (CPU default), ``"small-s2"`` (its scene tower at stride 2) or ``"resnet50"`` (the
            paper's towers).
        steps: optimiser steps.
        batch_size: grasps per n-pairs batch (the paper's 16).
        grasps_per_bin: 1 draws a batch's grasps independently (the paper's); k > 1 draws them k at a time from
            the same bin (each batch: random bins, up to k distinct grasps of each, until the batch is full), so
            that each grasp's negatives include objects that shared its scene: the distractors localisation must
            tell apart. Grasps of one bin are of different objects (a grasped object leaves the bin).
        lr: Adam learning rate (the paper's 1e-4); with ``lr_schedule="cosine"`` the rate of the first step.
        lr_schedule: ``"constant"`` (the paper's) or ``"cosine"`` (annealed from ``lr`` to 0 over ``steps``).
        reg_lambda: weight of the squared-norm regulariser (the paper's 0.0005).
        localisation_weight: weight of :func:`~g2v_sb3.representation.losses.localisation_loss` added to the
            n-pairs loss (0: the paper's loss alone, bit for bit the runs before the option).
        localisation_temperature: that term's softmax temperature.
        init: start from this checkpoint's weights (its towers; a new optimiser) instead of a random
            initialisation; None: random.
        augment: the authors' random crops and flips.
        flip_scenes_together: pre and post share their random flips (see
            :func:`g2v_sb3.representation.triplets.augment_triplets`; False is the authors' independent flips).
        val_fraction: fraction of bins held out for validation (and the "seen objects" evaluation).
        val_every: steps between validation passes (0: only at the end).
        checkpoint_every: steps between resumable checkpoints.
        seed: seeds the initialisation, the held-out bins, the batches and the augmentations.
        threads: torch intra-op threads (0: leave torch's default).
        log_dir: TensorBoard folder (None: no TensorBoard logs).
        max_triplets: read at most this many triplets (a quick run).
        time_limit_s: stop (and save) after this many seconds of training.
        progress: show a progress bar.
    """

    data: tuple[str, ...]
    out: str
    arch: str = "small"
    steps: int = 8000
    batch_size: int = 16
    grasps_per_bin: int = 1
    lr: float = 1e-4
    lr_schedule: str = "constant"
    reg_lambda: float = REG_LAMBDA
    localisation_weight: float = 0.0
    localisation_temperature: float = LOCALISATION_TEMPERATURE
    init: str | None = None
    augment: bool = True
    flip_scenes_together: bool = True
    val_fraction: float = 0.05
    val_every: int = 1000
    checkpoint_every: int = 500
    seed: int = 0
    threads: int = 0
    log_dir: str | None = None
    max_triplets: int | None = None
    time_limit_s: float | None = None
    progress: bool = True

    def __post_init__(self) -> None:
        if not isinstance(self.data, tuple) or not all(isinstance(d, str) and d for d in self.data):
            raise ValueError(f"data={self.data!r}: expected a tuple of collection folders")
        if not isinstance(self.out, str):
            raise ValueError(f"out={self.out!r}: expected a model file path")
        if self.arch not in ARCHS:
            raise ValueError(f"arch={self.arch!r}: expected one of {ARCHS}")
        for name in ("steps", "batch_size", "grasps_per_bin", "checkpoint_every"):
            check_positive_int(name, getattr(self, name))
        for name in ("val_every", "seed", "threads"):
            check_non_negative_int(name, getattr(self, name))
        if self.batch_size < 2:
            raise ValueError(f"batch_size={self.batch_size}: the n-pairs loss needs >= 2 grasps a batch")
        if not check_finite("lr", self.lr) > 0:
            raise ValueError(f"lr={self.lr}: expected > 0")
        if self.lr_schedule not in ("constant", "cosine"):
            raise ValueError(f"lr_schedule={self.lr_schedule!r}: expected 'constant' or 'cosine'")
        for name in ("reg_lambda", "localisation_weight"):
            if not check_finite(name, getattr(self, name)) >= 0:
                raise ValueError(f"{name}={getattr(self, name)}: expected a finite value >= 0")
        if not check_finite("localisation_temperature", self.localisation_temperature) > 0:
            raise ValueError(f"localisation_temperature={self.localisation_temperature}: expected > 0")
        if not 0.0 <= check_finite("val_fraction", self.val_fraction) < 1.0:
            raise ValueError(f"val_fraction={self.val_fraction}: expected 0 <= val_fraction < 1")
        if self.max_triplets is not None:
            check_positive_int("max_triplets", self.max_triplets)
        if self.time_limit_s is not None and not check_finite("time_limit_s", self.time_limit_s) > 0:
            raise ValueError(f"time_limit_s={self.time_limit_s}: expected a positive number of seconds, or None")

    def run_settings(self) -> dict[str, Any]:
        """The settings a resume must share with the run it goes on from (the data as absolute paths)."""
        d = asdict(self)
        d["data"] = [str(Path(p).resolve()) for p in self.data]
        ignore = RESUMABLE_CHANGES + (("steps",) if self.lr_schedule == "constant" else ())
        return {k: v for k, v in d.items() if k not in ignore}


class TrainResult(NamedTuple):
    """What a run made."""

    model: Grasp2Vec
    summary: dict[str, Any]


def _resume_path(out: Path) -> Path:
    return out.with_name(out.name + ".resume.pt")


def run_files(out: str | Path) -> tuple[Path, Path, Path]:
    """The files a run writes: the model (``out``), its resume checkpoint and its JSON summary."""
    out = Path(out)
    return out, _resume_path(out), out.with_name(out.name + ".json")


def check_out(config: TrainConfig, resume: bool, overwrite: bool) -> None:
    """Refuse, before anything is read or trained, an ``out`` that cannot be written, a fresh run over files an
    earlier run made (unless ``overwrite``), and ``resume`` together with ``overwrite``.
    """
    out = Path(config.out)
    if not config.out or out.is_dir() or config.out.endswith(os.sep):
        raise ValueError(f"out={config.out!r}: expected the path of a model file (.pt), not a folder")
    for parent in out.parents:
        if parent.exists() and not parent.is_dir():
            raise ValueError(f"out={config.out!r}: {parent} is a file, not a folder")
    if resume and overwrite:
        raise ValueError("--resume and --overwrite: expected one of them (go on from the checkpoint, or start again)")
    if not resume and not overwrite:
        check_no_clobber(run_files(out), "g2v-train-embedding",
                         "rerun with --resume to go on from the checkpoint, with --overwrite to start again, or "
                         "with another --out")


def _batch(data: Triplets, idx: np.ndarray, augment: bool, g: torch.Generator,
           flip_scenes_together: bool = True) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    pre = to_float_images(data.pregrasp[idx])
    post = to_float_images(data.postgrasp[idx])
    outcome = to_float_images(data.outcome[idx])
    if augment:
        pre, post, outcome = augment_triplets(pre, post, outcome, g, flip_scenes_together)
    fmt = torch.channels_last
    return pre.contiguous(memory_format=fmt), post.contiguous(memory_format=fmt), outcome.contiguous(memory_format=fmt)


class BatchSampler:
    """Draws the training batches' triplet indices (see ``TrainConfig.grasps_per_bin``).

    Args:
        bin_key: ``[N]`` the bin of each training triplet.
        batch_size: indices a batch.
        grasps_per_bin: 1: independent uniform draws; k > 1: bins in random order, up to k distinct triplets of
            each, until ``batch_size`` are drawn (a batch never holds one triplet twice).
    """

    def __init__(self, bin_key: np.ndarray, batch_size: int, grasps_per_bin: int = 1) -> None:
        self.n, self.batch_size, self.grasps_per_bin = len(bin_key), batch_size, grasps_per_bin
        _, inverse = np.unique(bin_key, return_inverse=True)
        order = np.argsort(inverse, kind="stable")
        self.bins = np.split(order, np.flatnonzero(np.diff(inverse[order])) + 1)
        if batch_size > self.n:
            raise ValueError(f"batch_size={batch_size}: expected at most the {self.n} training triplets")

    def __call__(self, rng: np.random.Generator) -> np.ndarray:
        """One batch of indices into the training triplets."""
        if self.grasps_per_bin == 1:
            return rng.integers(0, self.n, self.batch_size)
        picked: list[np.ndarray] = []
        used = [np.empty(0, dtype=np.int64)] * len(self.bins)  # rounds after the first skip what a bin gave
        n = 0
        while n < self.batch_size:
            for b in rng.permutation(len(self.bins)):
                members = np.setdiff1d(self.bins[b], used[b]) if used[b].size else self.bins[b]
                take = min(self.grasps_per_bin, members.size, self.batch_size - n)
                if take == 0:
                    continue
                chunk = rng.choice(members, take, replace=False)
                picked.append(chunk)
                used[b] = np.concatenate([used[b], chunk])
                n += take
                if n == self.batch_size:
                    break
        return np.concatenate(picked)


def validate(model: Grasp2Vec, data: Triplets) -> float:
    """Retrieval accuracy on ``data`` by dot product, the score the loss ranks by (the model is put back in
    training mode after).
    """
    was_training = model.training
    model.eval()
    emb = embed_triplets(model, data)
    model.train(was_training)
    return retrieval_accuracy(emb.pregrasp - emb.postgrasp, emb.outcome, data.object_id, "dot")


@torch.no_grad()
def recalibrate_batch_norm(model: Grasp2Vec, data: Triplets, batch_size: int, seed: int, n_batches: int = 100
                           ) -> None:
    """Replace the batch-norm running statistics by their exact average over ``n_batches`` training batches (not
    augmented, pre and post together as in training): the running averages of a short run lag the weights.
    """
    bns = [m for m in model.modules() if isinstance(m, torch.nn.BatchNorm2d)]
    momenta = [m.momentum for m in bns]
    for m in bns:
        m.reset_running_stats()
        m.momentum = None  # a cumulative average
    model.train()
    rng = np.random.default_rng(seed + 1)
    g = torch.Generator().manual_seed(seed + 1)
    for _ in range(n_batches):
        model(*_batch(data, rng.integers(0, len(data), batch_size), False, g))
    for m, momentum in zip(bns, momenta, strict=True):
        m.momentum = momentum


def train(config: TrainConfig, resume: bool = False, overwrite: bool = False) -> TrainResult:
    """Train a model as ``config`` says (see :class:`TrainConfig`); with ``resume``, go on from ``OUT.resume.pt``.

    Args:
        config: the run's settings.
        resume: go on from ``OUT.resume.pt`` (its settings must be ``config``'s, but for
            :data:`RESUMABLE_CHANGES`).
        overwrite: a fresh run may replace the files of an earlier one (refused without it).

    Raises:
        FileNotFoundError: a data folder has no shards.
        ValueError: the data holds fewer training triplets than a batch; ``out`` is a folder;
            :class:`~g2v_sb3.runfiles.RunFileError`: a fresh run over an earlier run's files, a resume without a
            checkpoint, an unreadable one, or one made with other settings (each difference named).
    """
    check_out(config, resume, overwrite)
    out = Path(config.out)
    ck: dict[str, Any] | None = None
    if resume:
        ck = load_checkpoint(_resume_path(out), "resume checkpoint (--resume)")
        saved = ck.get("settings") if isinstance(ck, dict) else None
        if saved is not None:  # checkpoints written before runs saved their settings cannot be compared
            check_same_settings(_resume_path(out), saved, config.run_settings(),
                                "resume with the saved settings, or train into another --out")
    if config.threads:
        torch.set_num_threads(config.threads)
    data = load_triplets(config.data, split="train", max_triplets=config.max_triplets)
    train_idx, val_idx = split_by_bin(data, config.val_fraction, config.seed)
    if train_idx.size < config.batch_size:
        raise ValueError(f"{train_idx.size} training triplets in {list(config.data)}: expected at least a batch "
                         f"({config.batch_size})")
    train_data, val_data = data.take(train_idx), data.take(val_idx)
    torch.manual_seed(config.seed)
    size = int(data.pregrasp.shape[1])
    model = Grasp2Vec(Grasp2VecConfig.named(config.arch, size, int(data.outcome.shape[1])))
    if config.init is not None:
        model = _init_from(config.init, model.config)
    model.train()
    optimizer = torch.optim.Adam(model.parameters(), lr=config.lr)
    g = torch.Generator().manual_seed(config.seed)
    rng = np.random.default_rng(config.seed)
    sample = BatchSampler(train_data.bin_key, config.batch_size, config.grasps_per_bin)
    step, elapsed, history = 0, 0.0, []
    if ck is not None:
        try:
            model.load_state_dict(ck["model"])
            optimizer.load_state_dict(ck["optimizer"])
            g.set_state(ck["generator"])
            rng.bit_generator.state = ck["rng"]
            step, elapsed, history = ck["step"], ck["elapsed"], ck["history"]
        except (KeyError, TypeError, RuntimeError, ValueError) as e:
            raise RunFileError(f"{_resume_path(out)}: not a resume checkpoint of this model ({e}); train into "
                               "another --out, or rerun with --overwrite to start again") from e
    writer = None
    if config.log_dir:
        from torch.utils.tensorboard import SummaryWriter

        writer = SummaryWriter(config.log_dir)
    bar = None
    if config.progress:
        from tqdm import tqdm

        bar = tqdm(total=config.steps, initial=step, desc="grasp2vec", file=sys.stderr, dynamic_ncols=True)
    summary_base = {"train_triplets": int(train_idx.size), "val_triplets": int(val_idx.size),
                    "data": [str(Path(p).resolve()) for p in config.data],
                    "sources": np.unique(data.source).tolist(), "heldout_bins": np.unique(val_data.bin_key).tolist()}
    t_window, n_window = time.perf_counter(), 0
    start = time.perf_counter() - elapsed
    while step < config.steps:
        idx = sample(rng)
        if config.lr_schedule == "cosine":
            for group in optimizer.param_groups:
                group["lr"] = config.lr * 0.5 * (1.0 + math.cos(math.pi * step / config.steps))
        pre, post, outcome = _batch(train_data, idx, config.augment, g, config.flip_scenes_together)
        if config.localisation_weight > 0:
            maps = model.scene_spatial(torch.cat([pre, post]))  # one batch-norm pass, as in model(...)
            pre_maps, post_maps = maps.split(pre.shape[0])
            emb_outcome = model.embed_outcome(outcome)
            terms = grasp2vec_loss_terms(pre_maps.mean(dim=(2, 3)), post_maps.mean(dim=(2, 3)), emb_outcome,
                                         config.reg_lambda)
            loc = localisation_loss(emb_outcome, pre_maps, post_maps, config.localisation_temperature)
            loss = terms.loss + config.localisation_weight * loc
        else:
            emb = model(pre, post, outcome)
            terms = grasp2vec_loss_terms(emb.pregrasp, emb.postgrasp, emb.outcome, config.reg_lambda)
            loc, loss = None, terms.loss
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        step += 1
        n_window += 1
        if step % 50 == 0 or step == config.steps:
            now = time.perf_counter()
            images_per_s = 3 * config.batch_size * n_window / (now - t_window)
            t_window, n_window = now, 0
            record = {"step": step, "loss": loss.item(), "anchor_to_outcome": terms.anchor_to_outcome.item(),
                      "outcome_to_anchor": terms.outcome_to_anchor.item(), "regularizer": terms.regularizer.item(),
                      "images_per_s": images_per_s, "wall_s": now - start}
            if loc is not None:
                record["localisation"] = loc.item()
            if config.val_every and step % config.val_every == 0 and len(val_data):
                record["val_retrieval"] = validate(model, val_data)
            history.append(record)
            if writer is not None:
                for k, v in record.items():
                    if k != "step":
                        writer.add_scalar(f"train/{k}", v, step)
            if bar is not None:
                bar.set_postfix(loss=f"{record['loss']:.3f}", img_s=f"{images_per_s:.0f}",
                                **({"val": f"{record['val_retrieval']:.2f}"} if "val_retrieval" in record else {}))
        if bar is not None:
            bar.update(1)
        is_late = config.time_limit_s is not None and time.perf_counter() - start > config.time_limit_s
        if step % config.checkpoint_every == 0 or step == config.steps or is_late:
            _save_resume(out, model, optimizer, g, rng, step, time.perf_counter() - start, history,
                         config.run_settings())
        if is_late:
            break
    if bar is not None:
        bar.close()
    wall = time.perf_counter() - start
    recalibrate_batch_norm(model, train_data, config.batch_size, config.seed)
    model.eval()
    summary = {**summary_base, "config": asdict(config), "steps": step,
               "wall_s": wall, "images_per_s": 3 * config.batch_size * step / max(wall, 1e-9),
               "threads": torch.get_num_threads(), "final_loss": history[-1]["loss"] if history else None,
               "val_retrieval": validate(model, val_data) if len(val_data) else None, "history": history[-40:]}
    if writer is not None:
        if summary["val_retrieval"] is not None:
            writer.add_scalar("val/retrieval", summary["val_retrieval"], step)
        writer.close()
    model.save(out, training=summary)
    out.with_name(out.name + ".json").write_text(json.dumps(summary, indent=1))
    return TrainResult(model, summary)


def _init_from(path: str, config: Grasp2VecConfig) -> Grasp2Vec:
    """A model of ``config`` holding the weights of the checkpoint at ``path`` (refused unless its towers and image
    sizes are ``config``'s).
    """
    if not Path(path).is_file():
        raise FileNotFoundError(f"init={path!r}: no checkpoint there")
    start = Grasp2Vec.load(path)
    if start.config != config:
        raise ValueError(f"init={path!r}: its model ({start.config.to_dict()}) differs from the one --arch and the "
                         f"data ask for ({config.to_dict()})")
    return start.train()


def _save_resume(out: Path, model: Grasp2Vec, optimizer: torch.optim.Optimizer, g: torch.Generator,
                 rng: np.random.Generator, step: int, elapsed: float, history: list[dict[str, Any]],
                 settings: dict[str, Any]) -> None:
    path = _resume_path(out)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    torch.save({"model": model.state_dict(), "optimizer": optimizer.state_dict(), "generator": g.get_state(),
                "rng": rng.bit_generator.state, "step": step, "elapsed": elapsed, "history": history,
                "settings": settings}, tmp)
    os.replace(tmp, path)


def parse_args(argv: Sequence[str] | None = None) -> tuple[TrainConfig, bool, bool]:
    """The command line of ``g2v-train-embedding``."""
    p = argparse.ArgumentParser(prog="g2v-train-embedding", description=__doc__.split("\n\n")[0])
    p.add_argument("--data", nargs="+", required=True, help="collection folder(s) from g2v-collect")
    p.add_argument("--out", required=True, help="model file to write (.pt)")
    d = TrainConfig(data=(), out="")
    p.add_argument("--arch", choices=["small", "small-s2", "resnet50"], default=d.arch)
    p.add_argument("--steps", type=int, default=d.steps)
    p.add_argument("--batch-size", type=int, default=d.batch_size)
    p.add_argument("--grasps-per-bin", type=int, default=d.grasps_per_bin,
                   help="draw a batch's grasps this many at a time from one bin (1: independently, the paper's)")
    p.add_argument("--lr", type=float, default=d.lr)
    p.add_argument("--lr-schedule", choices=["constant", "cosine"], default=d.lr_schedule)
    p.add_argument("--reg-lambda", type=float, default=d.reg_lambda)
    p.add_argument("--localisation-weight", type=float, default=d.localisation_weight,
                   help="weight of the label-free localisation term (0: the paper's loss alone)")
    p.add_argument("--localisation-temperature", type=float, default=d.localisation_temperature)
    p.add_argument("--init", default=None, help="start from this checkpoint's weights (a new optimiser)")
    p.add_argument("--no-augment", action="store_true")
    p.add_argument("--authors-flips", action="store_true", help="flip pre and post scenes independently")
    p.add_argument("--val-fraction", type=float, default=d.val_fraction)
    p.add_argument("--val-every", type=int, default=d.val_every)
    p.add_argument("--checkpoint-every", type=int, default=d.checkpoint_every)
    p.add_argument("--seed", type=int, default=d.seed)
    p.add_argument("--threads", type=int, default=d.threads, help="torch threads (0: torch's default)")
    p.add_argument("--log-dir", default=None, help="TensorBoard folder (default: OUT without suffix + _tb)")
    p.add_argument("--max-triplets", type=int, default=None)
    p.add_argument("--time-limit", type=float, default=None, help="stop after this many seconds")
    p.add_argument("--resume", action="store_true", help="go on from OUT.resume.pt (with the same settings)")
    p.add_argument("--overwrite", action="store_true",
                   help="start again over OUT, OUT.resume.pt and OUT.json of an earlier run (refused without it)")
    p.add_argument("--no-progress", action="store_true")
    a = p.parse_args(argv)
    if not a.out:
        p.error("--out='': expected the path of a model file (.pt)")
    log_dir = a.log_dir if a.log_dir is not None else str(Path(a.out).with_suffix("")) + "_tb"
    try:
        config = TrainConfig(
            data=tuple(a.data), out=a.out, arch=a.arch, steps=a.steps, batch_size=a.batch_size,
            grasps_per_bin=a.grasps_per_bin, lr=a.lr,
            lr_schedule=a.lr_schedule, reg_lambda=a.reg_lambda,
            localisation_weight=a.localisation_weight, localisation_temperature=a.localisation_temperature,
            init=a.init, augment=not a.no_augment,
            flip_scenes_together=not a.authors_flips,
            val_fraction=a.val_fraction, val_every=a.val_every, checkpoint_every=a.checkpoint_every, seed=a.seed,
            threads=a.threads, log_dir=log_dir, max_triplets=a.max_triplets, time_limit_s=a.time_limit,
            progress=not a.no_progress,
        )
    except ValueError as e:
        p.error(str(e))
    return config, bool(a.resume), bool(a.overwrite)


def cli(argv: Sequence[str] | None = None) -> None:
    """Entry point of ``g2v-train-embedding``."""
    config, resume, overwrite = parse_args(argv)  # argparse's own errors exit with status 2
    try:
        result = train(config, resume, overwrite)
    except (ValueError, FileNotFoundError) as e:
        print(f"g2v-train-embedding: error: {e}", file=sys.stderr)
        raise SystemExit(2) from None
    s = result.summary
    print(f"g2v-train-embedding: {s['steps']} steps in {s['wall_s']:.0f} s ({s['images_per_s']:.0f} images/s, "
          f"{s['threads']} threads); final loss {s['final_loss']:.3f}; validation retrieval "
          f"{s['val_retrieval'] if s['val_retrieval'] is None else round(s['val_retrieval'], 3)} "
          f"on {s['val_triplets']} held-out grasps -> {config.out}")


__all__ = ["RESUMABLE_CHANGES", "BatchSampler", "TrainConfig", "TrainResult", "check_out", "cli", "run_files", "train"]
