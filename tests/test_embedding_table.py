"""benchmarks/embedding_table.py: Table 1 a model, each in its own file named by the model; with ``--models``, the
plain reading is g2v-eval-embedding's, and the flip-averaged reading is invariant to mirroring every image (what
averaging over the flip means), on a real collection."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from benchmarks.embedding_table import flip_averaged, main, model_spec, paired_difference, parse_args, per_grasp_hits
from g2v_envs.collect import collect
from g2v_envs.protocol import CollectConfig
from g2v_sb3 import Grasp2Vec
from g2v_sb3.representation.embedding import PRETRAINED_NAMES
from g2v_sb3.representation.evaluate import evaluate_model
from g2v_sb3.representation.triplets import Triplets, load_triplets


@pytest.fixture(scope="module")
def novel(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("novel")
    collect(out, CollectConfig(n_grasps=24, object_split="test", seed=321), show_progress=False)
    return out


def mirrored(data: Triplets) -> Triplets:
    """Every image (and the mask) of ``data`` mirrored left-right."""
    def m(a: np.ndarray) -> np.ndarray:
        return np.ascontiguousarray(a[:, :, ::-1])

    return Triplets(m(data.pregrasp), m(data.postgrasp), m(data.outcome), m(data.mask), data.object_id,
                    data.bin_key, data.held)


def test_flip_averaged_reading_is_the_same_on_mirrored_images(novel: Path) -> None:
    model = Grasp2Vec.pretrained()
    data = load_triplets([novel], split="test")
    flipped = flip_averaged(model, data)
    assert flipped == flip_averaged(model, mirrored(data))
    # the towers are not mirror-symmetric, so the check above is not vacuous
    a, b = (model.embed_outcome(x.outcome[:4]).detach().numpy() for x in (data, mirrored(data)))
    assert np.abs(a - b).max() > 1e-3
    assert all(0.0 <= v <= 1.0 for v in flipped.values())


def test_rows_are_g2v_eval_embeddings_and_models_load_by_name_or_path(novel: Path, tmp_path: Path) -> None:
    path = PRETRAINED_NAMES["paper44_64"]
    out = tmp_path / "models.json"
    results = main(parse_args(["--data", str(novel), "--models", "paper44_64", f"copy={path}", "--out", str(out),
                               "--threads", "1"]))
    reference = evaluate_model(Grasp2Vec.load(path), load_triplets([novel], split="test"))
    for name in ("paper44_64", "copy"):
        row = results["models"][name]["plain"]["novel"]
        assert row["retrieval"] == reference["retrieval"] and row["localisation"] == reference["localisation"]
        assert "flips" not in results["models"][name]
    assert json.loads(out.read_text())["sets"] == {"novel": len(load_triplets([novel], split="test"))}
    assert "| copy |" in out.with_suffix(".md").read_text()
    with pytest.raises(ValueError, match="'nope': expected NAME=CHECKPOINT or a shipped name"):
        model_spec("nope")
    with pytest.raises(ValueError, match="'x=missing.pt': expected NAME=CHECKPOINT of an existing file"):
        model_spec("x=missing.pt")


def test_paired_differences_are_the_per_grasp_hits_differences(novel: Path, tmp_path: Path) -> None:
    data = load_triplets([novel], split="test")
    model = Grasp2Vec.pretrained(name="paper44_64")
    hits = per_grasp_hits(model, data)
    reference = evaluate_model(model, data)
    # the hits' means are the evaluation's figures
    assert hits["retrieval"].mean() == pytest.approx(reference["retrieval"])
    assert hits["localisation"].mean() == pytest.approx(reference["localisation"])
    # by hand: hits 1, 1, 0, 0 against 1, 0, 0, 1 differ by 0, 1, 0, -1: mean 0, s.e. sqrt(2/3) / 2
    mean, se = paired_difference(np.array([1, 1, 0, 0]), np.array([1, 0, 0, 1]))
    assert mean == 0.0 and se == pytest.approx(100 * np.sqrt(2 / 3) / 2)
    out = tmp_path / "paired.json"
    results = main(parse_args(["--data", str(novel), "--models", "paper44_64", "mixloc_64", "--paired-with",
                               "paper44_64", "--out", str(out), "--threads", "1"]))
    other = per_grasp_hits(Grasp2Vec.pretrained(name="mixloc_64"), data)
    got = results["paired"]["models"]["mixloc_64"]["novel"]
    assert got["retrieval"] == pytest.approx(paired_difference(other["retrieval"], hits["retrieval"]))
    assert got["localisation"][0] == pytest.approx(
        100 * (results["models"]["mixloc_64"]["plain"]["novel"]["localisation"] - reference["localisation"]))
    assert "Paired with `paper44_64`" in out.with_suffix(".md").read_text()
    with pytest.raises(SystemExit):
        parse_args(["--data", str(novel), "--models", "paper44_64", "--paired-with", "mixloc_64"])
    with pytest.raises(SystemExit):  # a comparison's flags without --models
        parse_args(["--data", str(novel), "--paired-with", "paper44_64"])


def test_table1_writes_one_file_a_model_named_by_it_and_reads_names_paths_or_both(tmp_path: Path) -> None:
    from benchmarks.embedding_table import DEFAULT_MODEL, table_model

    # the trap this guards: the default model's run must not overwrite another model's committed figures
    assert DEFAULT_MODEL == "mixloc32k_64"
    assert table_model("paper44_64") == ("paper44_64", PRETRAINED_NAMES["paper44_64"])
    assert table_model(str(PRETRAINED_NAMES["paper44_64"]))[0] == "paper44_64"  # a shipped file by its name
    other = tmp_path / "mine.pt"
    other.write_bytes(PRETRAINED_NAMES["paper44_64"].read_bytes())
    assert table_model(str(other)) == ("mine", other) and table_model(f"x={other}") == ("x", other)
    with pytest.raises(ValueError, match="'nope': expected a shipped name"):
        table_model("nope")
    args = parse_args(["--model", "mixloc32k_64", "paper44_64", "--results", str(tmp_path)])
    assert [n for n, _ in args.table_models] == ["mixloc32k_64", "paper44_64"]
    with pytest.raises(SystemExit):  # two models, one --out
        parse_args(["--model", "mixloc32k_64", "paper44_64", "--out", str(tmp_path / "t.json")])


def test_each_committed_table1_json_holds_the_model_its_name_says() -> None:
    from benchmarks.common import REPO_ROOT, RESULTS_DIR, STUDIES_RESULTS

    files = sorted([*RESULTS_DIR.glob("embedding_table_*.json"), *STUDIES_RESULTS.glob("embedding_table_*.json")])
    assert files
    for path in files:
        data = json.loads(path.read_text())
        name = path.stem.removeprefix("embedding_table_")
        assert data["model_name"] == name and Path(data["model"]).stem == name, path
        assert (REPO_ROOT / data["model"]).is_file(), path  # the weights it names, by their path in the checkout
