"""Algorithm 1's grasps (the Table 2 loop) as a Minari dataset: offline RL for instance grasping.

Each grasp of a run (``run_loop``'s folder: ``config.json`` and ``chunks/``) becomes a one-step episode of the
run's instance env (``g2v/KukaInstanceGrasp-v0``; ``dataset.recover_environment()`` makes it again):

- observations: ``Dict(observation=scene, desired_goal=goal image, achieved_goal=outcome image)``, before (the
  gripper empty) and after the grasp; the goal is the grasp's goal as Algorithm 1 had it: the commanded goal in
  the instance phase, and in the goal phase (goal-blind grasps) the earlier outcome of the bin it was labelled
  against. Goal-phase grasps made before the bin had any outcome have no goal and are left out (the description
  says how many).
- actions: the pose action (``Box(-1, 1, (3,))``).
- rewards: instance success by the simulation's identities (the goal object rose with the gripper), the env's
  own reward had it been told what the goal shows. The label-free signals are in the infos.

Infos (one entry per observation; the reset's entry has no outcome: ``grasp_success`` False, -1 and NaN):

=================  ======================  ==================================================================
key                shape, dtype            meaning
=================  ======================  ==================================================================
``grasp_success``  bool                    the gripper holds something (the label-free ``r_any``)
``label``          float32                 the run's label for the desired goal (PL / ES / Aux / oracle, as the
                                           learner was trained); NaN where its scheme labels that goal nothing
``similarity``     float32                 the run's ES similarity of goal and outcome (NaN: no outcome or no ES)
``held_objects``   ``(n_objects,)`` int64  what rose with the gripper, -1 padded (simulation truth)
``goal_objects``   ``(n_objects,)`` int64  what the goal image shows, -1 padded (simulation truth)
``commanded``      bool                    the instance phase (the goal was commanded); False: goal phase
``source``         int64                   who chose the action: index into :data:`SOURCES`
``bin``, ``k``     int64                   the bin and the grasp's index in it
``goal_k``         int64                   the index in the bin of the grasp whose outcome is the goal
``other_k``        int64                   the same for the auxiliary goal ``g'`` (-1: none)
=================  ======================  ==================================================================

Example::

    from g2v_sb3.instance.datasets import export_run
    dataset = export_run("out/ablation/row_8", "g2v/KukaInstanceGrasp/algorithm1-row8-v0")
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from g2v_envs.minari_io import (
    DEFAULT_COLLECTION_ID,
    DatasetWriter,
    EpisodeRecord,
    check_dataset_id,
    datasets_root,
    record_collection,
)
from g2v_envs.protocol import CollectConfig
from g2v_envs.shards import pad_ids
from g2v_sb3.instance.algorithm1.config import LoopConfig, make_env
from g2v_sb3.instance.algorithm1.labels import algorithm1_labels, grasp_score
from g2v_sb3.runfiles import read_json

#: The ``source`` info's codes.
SOURCES = ("goal_phase", "indiscriminate", "random", "policy")


def _vectors(config: LoopConfig, goal: dict[str, Any], outcome: dict[str, Any]) -> tuple[Any, Any]:
    key = "ae" if config.uses_autoencoder else "emb"
    return goal.get(key), outcome.get(key)


def _label(config: LoopConfig, bin_records: Sequence[dict[str, Any]], r: dict[str, Any]) -> tuple[float, float]:
    """The run's label of ``r`` for its goal, and the ES similarity (NaN where there is none)."""
    scheme = config.labels
    goal, other = bin_records[r["goal"]], bin_records[r["other"]] if r["other"] >= 0 else None
    sims: list[float | None] = [None, None]
    if r["grasped"]:
        sims = [grasp_score(scheme, g["held"], r["held"], *_vectors(config, g, r))
                if g is not None else None for g in (goal, other)]
    labels = algorithm1_labels(scheme, r["grasped"], r["goal"], r["other"] if other is not None else None,
                               r["k"], sims[0], sims[1])
    label = next((reward for g, reward in labels if g == r["goal"] and g != r["k"]), float("nan"))
    return float(label), float("nan") if sims[0] is None else float(sims[0])


def _chunks(run: Path) -> list[Path]:
    paths = sorted((run / "chunks").glob("chunk_*.pt"))
    if not (run / "config.json").exists() or not paths:
        raise FileNotFoundError(f"run folder {run}: expected an Algorithm 1 run (config.json and chunks/chunk_*.pt, "
                                "as run_loop or benchmarks/ablation.py --work writes)")
    return paths


def run_progress(run: str | Path, config: LoopConfig | None = None) -> tuple[int, int]:
    """(chunks of grasps on disk, chunks the run makes) of an Algorithm 1 run's folder."""
    run = Path(run)
    if config is None:
        config = LoopConfig.from_dict(read_json(run / "config.json", "run's settings"))
    return len(_chunks(run)), config.n_chunks


def export_run(run: str | Path, dataset_id: str | None = None, *, overwrite: bool = False,
               progress: Callable[[int, int], None] | None = None) -> Any:
    """Write an Algorithm 1 run's grasps as a Minari dataset (see the module's docstring for its layout).

    Args:
        run: the run's folder (finished or not: its chunks so far).
        dataset_id: the Minari id; default ``g2v/KukaInstanceGrasp/algorithm1-<name>-v0`` (the run's name,
            letters and digits only, e.g. ``row8`` for ``benchmarks/ablation.py``'s ``"row 8"``).
        overwrite: replace a dataset of that id.
        progress: called with ``(chunks done, chunks)``.

    Returns:
        The ``MinariDataset``. A run stopped (or still going) before its last chunk is exported as far as it got,
        and says so: the dataset's description starts "a partial run: K of N chunks" (see :func:`run_progress`).
    """
    run = Path(run)
    paths = _chunks(run)
    config = LoopConfig.from_dict(read_json(run / "config.json", "run's settings"))
    done, total = run_progress(run, config)
    slug = "".join(ch for ch in config.name if ch.isalnum()) or "run"
    dataset_id = dataset_id or f"g2v/KukaInstanceGrasp/algorithm1-{slug}-v0"
    env = make_env("train", config)
    empty = np.array(env.unwrapped.world.empty_outcome)  # type: ignore[attr-defined]
    n = config.n_objects
    partial = f"a partial run: {done} of {total} chunks (it was stopped before its end, or is still going). " \
        if done < total else ""
    description = (f"{partial}Algorithm 1 (Jang et al. 2018), run {config.name!r} "
                   f"(goal conditioning {config.conditioning}, "
                   f"scene {config.scene}, labels {config.labels.name}): every grasp of {len(paths)} chunks of the run "
                   f"{json.dumps(config.to_dict())}; "
                   "one-step episodes, reward = instance success by identity; infos as in "
                   "g2v_sb3.instance.datasets")
    writer = DatasetWriter(dataset_id, env, overwrite=overwrite, algorithm_name=f"Algorithm 1, {config.name}",
                           description=description)
    skipped = 0
    try:
        for c, path in enumerate(paths):
            records = torch.load(path, map_location="cpu", weights_only=False)["records"]
            if records and "next_scene" not in records[0]:
                raise ValueError(f"{path}: written by an older run_loop that did not keep the scene after each "
                                 "grasp (next_scene); rerun the row to export it")
            by_bin: dict[int, list[dict[str, Any]]] = {}
            for r in records:
                by_bin.setdefault(r["bin"], []).append(r)
            for bin_records in by_bin.values():
                for r in bin_records:
                    if r["goal"] < 0:
                        skipped += 1
                        continue
                    goal = bin_records[r["goal"]]
                    label, similarity = _label(config, bin_records, r)
                    common = {"goal_objects": pad_ids(goal["held"], n), "commanded": r["source"] != "goal_phase",
                              "source": np.int64(SOURCES.index(r["source"])), "bin": np.int64(r["bin"]),
                              "k": np.int64(r["k"]), "goal_k": np.int64(r["goal"]), "other_k": np.int64(r["other"])}
                    before = {"grasp_success": False, "label": np.float32("nan"), "similarity": np.float32("nan"),
                              "held_objects": pad_ids([], n), **common}
                    after = {"grasp_success": bool(r["grasped"]), "label": np.float32(label),
                             "similarity": np.float32(similarity), "held_objects": pad_ids(r["held"], n), **common}
                    outcome = r["outcome"] if r["grasped"] else empty
                    episode = EpisodeRecord({"observation": r["scene"], "desired_goal": goal["outcome"],
                                             "achieved_goal": empty}, before)
                    success = bool(set(r["held"]) & set(goal["held"]))
                    episode.step(r["action"], {"observation": r["next_scene"], "desired_goal": goal["outcome"],
                                               "achieved_goal": outcome}, float(success), True, False, after)
                    writer.add(episode)
            if progress is not None:
                progress(c + 1, len(paths))
        dataset = writer.close()
    finally:
        env.close()
    if skipped:
        dataset.storage.update_metadata({"description": f"{description}; {skipped} goal-phase grasps made before "
                                                        "their bin had any outcome (no goal) are left out"})
    return dataset


# -- the command ----------------------------------------------------------------------------------------------
def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="g2v-minari", description="Write Minari datasets (lossless HDF5, under MINARI_DATASETS_PATH or "
        "~/.minari/datasets): the collector's grasps, or an Algorithm 1 run's. Load one with "
        "minari.load_dataset(ID).")
    sub = p.add_subparsers(dest="what", required=True)
    c = sub.add_parser("collection", help="record g2v-collect's protocol on N bins, every grasp (failures too)")
    c.add_argument("--n-bins", type=int, required=True, help="bins to record")
    c.add_argument("--id", default=DEFAULT_COLLECTION_ID, help="dataset id (default: %(default)s)")
    c.add_argument("--split", default="train", choices=("train", "test"), help="object split")
    c.add_argument("--n-objects", type=int, default=6)
    c.add_argument("--image-size", type=int, default=64)
    c.add_argument("--after-grasp", default="remove", choices=("remove", "return"))
    c.add_argument("--grasps-per-bin", type=int, default=10)
    c.add_argument("--policy", default="scripted", help="scripted, random or package.module:factory")
    c.add_argument("--seed", type=int, default=0)
    c.add_argument("--overwrite", action="store_true", help="replace a dataset of that id")
    r = sub.add_parser("run", help="an Algorithm 1 run folder (benchmarks/ablation.py --work ROW folder)")
    r.add_argument("folder", type=Path)
    r.add_argument("--id", default=None, help="dataset id (default: g2v/KukaInstanceGrasp/algorithm1-<run name>-v0)")
    r.add_argument("--overwrite", action="store_true", help="replace a dataset of that id")
    return p


def cli(argv: list[str] | None = None) -> None:
    """``g2v-minari``: see ``g2v-minari --help``."""
    from tqdm import tqdm

    args = _parser().parse_args(argv)
    try:
        if args.what == "collection":
            check_dataset_id(args.id)  # before any bin is collected
            config = CollectConfig(n_grasps=1, object_split=args.split, seed=args.seed, n_objects=args.n_objects,
                                   image_size=args.image_size, after_grasp=args.after_grasp,
                                   grasps_per_bin=args.grasps_per_bin, policy=args.policy)
            with tqdm(total=args.n_bins, desc="g2v-minari", unit="bin") as bar:
                dataset = record_collection(config, args.n_bins, args.id, overwrite=args.overwrite,
                                            progress=lambda done, _: bar.update(done - bar.n))
            dataset_id = args.id
        else:
            with tqdm(desc="g2v-minari", unit="chunk") as bar:
                def step(done: int, total: int) -> None:
                    bar.total = total
                    bar.update(done - bar.n)
                dataset = export_run(args.folder, args.id, overwrite=args.overwrite, progress=step)
            dataset_id = dataset.spec.dataset_id
            done, total = run_progress(args.folder)
            if done < total:
                print(f"g2v-minari: note: {args.folder} is a partial run: {done} of {total} chunks exported (it was "
                      "stopped before its end, or is still going)", file=sys.stderr)
    except (ValueError, FileExistsError, FileNotFoundError, ImportError) as e:
        print(f"g2v-minari: error: {e}", file=sys.stderr)
        raise SystemExit(2) from None
    print(f"{dataset_id}: {dataset.total_episodes} episodes, {dataset.total_steps} steps, in {datasets_root()}\n"
          f"load it:  import minari; dataset = minari.load_dataset({dataset_id!r})")


if __name__ == "__main__":
    cli()
