"""How right Table 2's labels are: each row's stored tuples read against the simulation's truth.

Algorithm 1 labels grasps without identities (PL, Aux(0), ES by embedding similarity); the simulation knows which
object each grasp lifted and which object each goal image shows. This script rebuilds each row's
:class:`~g2v_sb3.instance.algorithm1.learner.TupleStore` from its run folder's chunks (the records the collectors
wrote, under ``--work``) and reports :meth:`~g2v_sb3.instance.algorithm1.learner.TupleStore.label_quality` by kind
of tuple: how many there are, how many are true, the mean reward where the truth is 1 and where it is 0, and the
share on the wrong side of 0.5. A finished row's ``result.json`` carries the same figures (``label_quality``) once
it was run with them; this script gives them to the rows run before, while their run folders exist.

Usage:
    python benchmarks/studies/label_quality.py --preset cpu10k                  # every row with a run folder
    python benchmarks/studies/label_quality.py --preset cpu10k --rows 3u,4u,7u

Writes ``ablation_<preset>_labels.json`` into ``--results`` (default ``benchmarks/studies/results``, beside the
older tables' JSON; merged with what it held: a row whose run folder is gone keeps its figures) and prints a table;
``benchmarks/ablation.py --preset <preset> --report`` adds it to the report when it lies beside the table's JSON.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np
import torch

if __package__ in (None, ""):  # run as `python benchmarks/studies/label_quality.py`: `benchmarks` is the checkout's
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from benchmarks import common  # noqa: E402
from benchmarks.ablation_report import label_markdown  # noqa: E402
from benchmarks.studies import flags  # noqa: E402
from g2v_sb3.instance.algorithm1 import LoopConfig  # noqa: E402
from g2v_sb3.instance.algorithm1.learner import TupleStore  # noqa: E402


def row_label_quality(run: Path) -> dict[str, Any]:
    """The label quality of the run folder ``run`` (its ``config.json`` and every chunk in ``chunks/``).

    Raises:
        FileNotFoundError: ``run`` has no ``config.json`` or no chunks.
    """
    config_path = run / "config.json"
    if not config_path.exists():
        raise FileNotFoundError(f"{run} has no config.json: expected an Algorithm 1 run folder")
    config = LoopConfig.from_dict(LoopConfig.with_defaults(json.loads(config_path.read_text())))
    chunks = sorted((run / "chunks").glob("chunk_*.pt"))
    if not chunks:
        raise FileNotFoundError(f"{run}/chunks holds no chunk_*.pt: expected the run's collected chunks")
    # The scenes are not needed to read labels: a one-number stand-in keeps the store small.
    store = TupleStore(config, lambda images: np.zeros((len(images), 1), np.float16))
    for path in chunks:
        store.add_chunk(torch.load(path, map_location="cpu", weights_only=False)["records"])
    labels = config.labels.name + (" (autoencoder)" if config.uses_autoencoder else "")
    return {"labels": labels, "chunks": len(chunks), "grasps": store.n_grasps,
            "label_counts": store.label_counts, "quality": store.label_quality()}


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Read the rows' run folders, write the JSON, print the table; returns what it wrote."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], parents=[flags.parent_parser()])
    p.add_argument("--preset", default="cpu10k", help="the ablation preset whose rows to read (default: cpu10k)")
    p.add_argument("--rows", default=None, help="comma-separated row keys (default: every row with a run folder)")
    p.add_argument("--work", type=Path, default=Path("out/ablation"), help="the ablation's run folders")
    args = p.parse_args(argv)
    base = args.work / args.preset
    keys = [k.strip() for k in args.rows.split(",")] if args.rows else sorted(
        d.name.removeprefix("row_") for d in base.glob("row_*") if (d / "chunks").is_dir())
    if not keys:
        raise SystemExit(f"no run folders under {base}: expected row_<key>/chunks (run benchmarks/ablation.py)")
    path = common.results_path(f"ablation_{args.preset}_labels", args.results)
    data = json.loads(path.read_text()) if path.exists() else {}
    rows: dict[str, Any] = dict(data.get("rows", {}))
    for key in keys:
        rows[key] = row_label_quality(base / f"row_{key}")
        print(f"row {key}: {rows[key]['grasps']} grasps read", flush=True)
    rows = dict(sorted(rows.items()))
    out = {"preset": args.preset, "rows": rows}
    print(label_markdown(rows))
    common.write_results(f"ablation_{args.preset}_labels", out, args.results)
    return out


if __name__ == "__main__":
    main()
