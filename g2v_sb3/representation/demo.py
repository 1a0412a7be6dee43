"""The main job's embedding part: the shipped grasp2vec model on freshly collected grasps of objects it never saw.

Collects a few bins of scripted grasps on the ``test`` object split, then with ``Grasp2Vec.pretrained()``
retrieves each grasped object's outcome from the scene difference and localises it in the pre-grasp scene; writes
``embedding_heatmaps.png``, ``embedding_retrievals.png`` and ``embedding_demo.json``
(``python -m g2v_sb3.representation.demo``).
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from g2v_envs.collect import CollectConfig, collect
from g2v_sb3.representation.embedding import Grasp2Vec
from g2v_sb3.representation.evaluate import evaluate_model
from g2v_sb3.representation.metrics import embed_triplets, heatmaps, retrieve
from g2v_sb3.representation.pictures import save_heatmaps, save_retrievals
from g2v_sb3.representation.triplets import load_triplets


def run(out: Path, n_grasps: int, seed: int) -> dict[str, Any]:
    """Collect ``n_grasps`` novel-object triplets, evaluate the shipped model on them, draw; return the figures."""
    model = Grasp2Vec.pretrained()
    size = model.config.image_size
    with tempfile.TemporaryDirectory() as tmp:
        collect(tmp, CollectConfig(n_grasps=n_grasps, object_split="test", seed=seed, image_size=size),
                show_progress=False)
        data = load_triplets(tmp)
    figures = evaluate_model(model, data)
    picks = np.arange(min(8, len(data)))
    save_heatmaps(out / "embedding_heatmaps.png", data.take(picks), heatmaps(model, data.take(picks)))
    emb = embed_triplets(model, data)
    retrieved = retrieve(emb.pregrasp - emb.postgrasp, emb.outcome)
    save_retrievals(out / "embedding_retrievals.png", data, picks, retrieved[picks])
    (out / "embedding_demo.json").write_text(json.dumps(figures, indent=1))
    return figures


def cli(argv: list[str] | None = None) -> None:
    """``python -m g2v_sb3.representation.demo [--out out] [--n-grasps 60]``."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", default="out")
    p.add_argument("--n-grasps", type=int, default=60)
    p.add_argument("--seed", type=int, default=100)
    a = p.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    f = run(out, a.n_grasps, a.seed)
    print(f"shipped grasp2vec on {f['n_triplets']} fresh grasps of {f['n_objects']} novel objects: retrieval "
          f"{f['retrieval']:.2f}, localisation {f['localisation']:.2f} (chance {f['localisation_chance']:.2f}) -> "
          f"{out / 'embedding_heatmaps.png'}, {out / 'embedding_retrievals.png'}")


if __name__ == "__main__":
    cli()
