"""Two looks behind a row's label figures (``benchmarks/studies/label_quality.py``), from its run folder's first
chunks.

- The spread of its ES model's similarities: percentiles of the cosine between every two outcome embeddings of the
  chunks' holds, as stored (``emb``: grasp2vec's ``phi_o``; ``ae``: the autoencoder's, rows with ``es_model=
  "autoencoder"``) and centred on their mean. A model whose cosines all sit near 1 scores every goal as reached.
- The holds that hold nothing: grasps the finger check called a hold with no object lifted, their outcome images
  in a PNG (beside a few real holds, for comparison).

Usage:
    python benchmarks/studies/label_inspect.py out/ablation/cpu10k_paper44/row_5u --chunks 5

Writes ``benchmarks/studies/results/label_inspect_<row folder>.json`` and ``.png``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch

if __package__ in (None, ""):  # run as a script: the repository root on the path, for ``benchmarks.common``
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from benchmarks import common  # noqa: E402
from benchmarks.studies import flags  # noqa: E402

PERCENTILES = (0, 1, 10, 50, 90, 99, 100)


def cosine_spread(vectors: np.ndarray) -> dict[str, list[float]]:
    """Percentiles (:data:`PERCENTILES`) of the cosine between every two rows of ``vectors``, as given and centred
    on their mean.
    """
    out = {}
    for name, v in (("as_stored", vectors), ("centred", vectors - vectors.mean(0))):
        unit = v / np.maximum(np.linalg.norm(v, axis=1, keepdims=True), 1e-8)
        pairs = (unit @ unit.T)[np.triu_indices(len(v), 1)]
        out[name] = [round(float(x), 4) for x in np.percentile(pairs, PERCENTILES)]
    return out


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Read the chunks, print and write the figures and the picture."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], parents=[flags.parent_parser()])
    p.add_argument("run", type=Path, help="an Algorithm 1 run folder (chunks/chunk_*.pt)")
    p.add_argument("--chunks", type=int, default=5, help="how many of its first chunks to read (default 5)")
    p.add_argument("--images", type=int, default=12, help="holds that hold nothing to draw (default 12)")
    args = p.parse_args(argv)
    paths = sorted((args.run / "chunks").glob("chunk_*.pt"))[:args.chunks]
    if not paths:
        p.error(f"{args.run}/chunks holds no chunk_*.pt: expected an Algorithm 1 run folder")
    holds = [r for path in paths for r in torch.load(path, map_location="cpu", weights_only=False)["records"]
             if r["grasped"]]
    if len(holds) < 2:
        p.error(f"{args.run}: {len(holds)} holds in its first {len(paths)} chunks; expected at least 2")
    empty = [r for r in holds if not r["held"]]
    out: dict[str, Any] = {"run": str(args.run), "chunks": len(paths), "holds": len(holds),
                           "holding_nothing": len(empty), "holding_nothing_share": len(empty) / len(holds),
                           "percentiles": list(PERCENTILES),
                           "cosines": {key: cosine_spread(np.stack([r[key] for r in holds]))
                                       for key in ("emb", "ae") if key in holds[0]}}
    for key, spread in out["cosines"].items():
        print(f"{key}: cosine percentiles {PERCENTILES}: as stored {spread['as_stored']}, centred {spread['centred']}")
    print(f"{len(empty)} of {len(holds)} holds lifted nothing ({100 * out['holding_nothing_share']:.1f} %)")
    name = f"label_inspect_{args.run.name}"
    shown = [r["outcome"] for r in empty[:args.images]]
    if shown:
        real = [r["outcome"] for r in holds if r["held"]][:6]
        rows = [shown[i:i + 6] for i in range(0, len(shown), 6)] + [real]
        blank = np.full_like(shown[0], 255)
        grid = np.concatenate([np.concatenate(r + [blank] * (6 - len(r)), 1) for r in rows], 0)
        png = Path(args.results) / f"{name}.png"
        png.parent.mkdir(parents=True, exist_ok=True)
        cv2.imwrite(str(png), cv2.resize(grid[..., ::-1], None, fx=2, fy=2, interpolation=cv2.INTER_NEAREST))
        out["picture"] = f"{png.name}: the first rows holds that lifted nothing, the last real holds"
    common.write_results(name, out, args.results)
    return out


if __name__ == "__main__":
    main()
