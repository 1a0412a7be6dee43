"""The paper's Table 2 as data: each row's goal conditioning, labels and scene encoder, and the paper's figures.

A row is a name for :class:`~g2v_sb3.instance.algorithm1.LoopConfig` settings: the library knows no rows, only settings
(:func:`Row.settings`). Rows ``1``-``8`` are the paper's (rows 2-7 condition on the goal image through the critic's own
CNN, row 8 on the frozen ``phi_o(g)``); ``2e``, ``3e``, ``4e``, ``5e``, ``7e`` are rows 2-7's label schemes with
``phi_o(g)`` conditioning (row 6's is row 8, so there is no ``6e``); ``6s`` is row 6 with the critic's own scene tower
instead of grasp2vec's frozen one; ``2p`` and ``6p`` are rows 2 and 6 with the learner the offline study picked
(``benchmarks/studies/goal_critic_study.py``: the batch-normalised goal CNN shaped like ``phi_o``, every goal of the
bin's set labelled after each hold, and one gradient step a grasp instead of three: the study learned with 0.15-0.5);
``2c`` and ``6c`` are ``2p`` and ``6p`` with the learning rate decayed by a cosine over the run's chunks (the study's
best readings came at the end of such a decay); ``2r`` and ``6r`` are ``2p`` and ``6p`` whose policy is a fresh critic
refitted over the whole store after the last chunk (``LoopConfig.refit_steps``: the chunks' critics, trained on a
growing store, stay at chance among a bin's goals); ``2g`` and ``6g`` are ``2r`` and ``6r`` whose proposals are the
grasp-success critic's ranked candidates (``LoopConfig.proposer="critic"``) instead of the depth planner's object
pixels, and ``1g`` is row 1 with them (their indiscriminate baseline). Rows 1 and 8 also run the composite goals.

Example:
    >>> ROWS["7"].settings()["labels"]
    LabelScheme(pl=True, es=True, aux='es', oracle=False, goal_free=False)
    >>> ROWS["5"].settings()["es_model"], ROWS["8"].settings()["composite"]
    ('autoencoder', True)
    >>> [r.key for r in iter_rows("1, 6s")]
    ['1', '6s']
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Any

from g2v_sb3.reward.labels import LabelScheme


def _refitted(steps: int) -> str:
    """The title's word for a refit of ``steps`` (1,500, the first rows' refit, goes unsaid)."""
    return "refitted" if steps == 1500 else f"refitted {steps:,} steps"


@dataclass(frozen=True)
class Row:
    """One row of Table 2.

    Attributes:
        key: the row's key (``"1"``-``"8"``, ``"2e"``..., ``"6s"``).
        conditioning: ``"none"``, ``"image"`` (raw image CNN) or ``"embedding"`` (``phi_o(g)``).
        labels: the label scheme.
        labels_name: the paper's name of the scheme (Table 2's column).
        es_model: the embedding that scores ES (``"grasp2vec"`` or ``"autoencoder"``).
        scene: the critic's scene encoder (``"grasp2vec"`` or ``"own"``).
        composite: the row also evaluates composite goals.
        paper: the paper's (seen, unseen) success, %, where it reports the row.
        learner: further :class:`~g2v_sb3.instance.algorithm1.LoopConfig` settings of the critic and its labels
            (e.g. ``goal_encoder``, ``label_goal_set``, ``steps_per_grasp``); empty: the defaults.
    """

    key: str
    conditioning: str
    labels: LabelScheme
    labels_name: str
    es_model: str = "grasp2vec"
    scene: str = "grasp2vec"
    composite: bool = False
    paper: tuple[float, float] | None = None
    learner: tuple[tuple[str, Any], ...] = ()

    @property
    def title(self) -> str:
        """The goal-conditioning column of the table."""
        cond = {"none": "indiscriminate grasping", "image": "raw image CNN", "embedding": "phi_o(g)"}[
            self.conditioning]
        scene = "" if self.scene == "grasp2vec" else ", own scene tower"
        settings = dict(self.learner)
        parts = [name for name, on in (("the study's learner", "goal_encoder" in settings),
                                       ("cosine rate", settings.get("lr_schedule") == "cosine"),
                                       ("the stride-2 goal CNN", settings.get("goal_encoder") == "pooled_s2"),
                                       ("bfloat16", settings.get("precision") == "bfloat16"),
                                       (_refitted(settings.get("refit_steps", 0)),
                                        settings.get("refit_steps", 0) > 0),
                                       ("grasp critic's proposals", settings.get("proposer") == "critic"),
                                       ("the grasp critic's proposals once trained",
                                        settings.get("eval_proposer") == "critic")) if on]
        learner = "".join(f", {p}" for p in parts)
        return f"{cond}{scene}{learner}"

    def settings(self) -> dict[str, Any]:
        """The row's :class:`~g2v_sb3.instance.algorithm1.LoopConfig` settings (its name included)."""
        return {"name": f"row {self.key}", "conditioning": self.conditioning, "scene": self.scene,
                "labels": self.labels, "es_model": self.es_model, "composite": self.composite, **dict(self.learner)}


#: The label schemes of rows 2-7: (labels, the paper's name, the ES model).
_SCHEMES: dict[str, tuple[LabelScheme, str, str]] = {
    "2": (LabelScheme(pl=True, es=True, oracle=True), "oracle labels", "grasp2vec"),
    "3": (LabelScheme(pl=True), "PL", "grasp2vec"),
    "4": (LabelScheme(pl=True, aux="zero"), "PL + Aux(0)", "grasp2vec"),
    "5": (LabelScheme(pl=True, es=True), "PL + ES (autoencoder)", "autoencoder"),
    "6": (LabelScheme(pl=True, es=True), "PL + ES (grasp2vec)", "grasp2vec"),
    "7": (LabelScheme(pl=True, es=True, aux="es"), "PL + Aux + ES (grasp2vec)", "grasp2vec"),
}
#: The paper's Table 2 (seen, unseen), %.
PAPER: dict[str, tuple[float, float]] = {
    "1": (18.3, 21.9), "2": (83.9, 43.7), "3": (50.4, 41.1), "4": (22.1, 19.0), "5": (18.7, 20.9),
    "6": (80.1, 53.9), "7": (78.0, 58.9), "8": (78.4, 45.4)}
#: The paper's composite-goal figures (the row-8 policy).
PAPER_COMPOSITE = (51.9, 42.9)

#: The learner the offline study picked (rows ``2p``, ``6p``).
STUDY_LEARNER: tuple[tuple[str, Any], ...] = (("goal_encoder", "pooled"), ("label_goal_set", True),
                                              ("steps_per_grasp", 1.0))
#: The refit of rows ``2r``, ``6r``: 1,500 steps from scratch over the whole store, the study's recipe at 3k grasps.
REFIT: tuple[tuple[str, Any], ...] = (("refit_steps", 1500),)
#: The proposals of rows ``2g``, ``6g``: the grasp-success critic's first candidates.
GRASP_CRITIC: tuple[tuple[str, Any], ...] = (("proposer", "critic"),)
#: Row ``6t``: collected as row ``6r`` (the depth planner's jittered proposals), validated and evaluated on the
#: grasp-success critic's proposals.
CRITIC_AT_TEST: tuple[tuple[str, Any], ...] = (("eval_proposer", "critic"),)
#: Rows ``2u``, ``6u``: ``2t`` and ``6t`` with a refit three times as long, the steps the 10k store needed offline
#: (``benchmarks/table2_eval.py refit``: 1,500 steps read 56.7 / 44.3 there, 4,500 read 60.7 / 50.3 and 63.0 / 50.7).
REFIT_LONG: tuple[tuple[str, Any], ...] = (("refit_steps", 4500),)
#: Row ``7f``: row ``7u``'s learner made cheaper (aiming at 3x): the stride-2 goal CNN, bfloat16 autocast, the
#: refit on two threads (``benchmarks/studies/learner_speed.py``: 2.5x ``7u``'s updates/s on one thread, 3.35x on two).
FAST_LEARNER: tuple[tuple[str, Any], ...] = (("goal_encoder", "pooled_s2"), ("precision", "bfloat16"),
                                             ("refit_threads", 2))
#: The rows of the ~10k-grasp table (preset ``cpu10k``): every paper row with the recipe of ``6u``.
U_ROWS = ["1u", "2u", "3u", "4u", "5u", "6u", "7u", "8u"]


def _u_learner(labels: LabelScheme, conditioning: str) -> tuple[tuple[str, Any], ...]:
    """Row ``6u``'s learner for another row's labels and conditioning: the study's goal CNN where the goal is an
    image, every goal of the set labelled where the labels score goals (ES; PL alone scores none), one step a grasp,
    the 4,500-step refit, the grasp critic's proposals once trained.
    """
    encoder = (("goal_encoder", "pooled"),) if conditioning == "image" else ()
    goal_set = (("label_goal_set", True),) if labels.es else ()
    return (*encoder, *goal_set, ("steps_per_grasp", 1.0), *REFIT_LONG, *CRITIC_AT_TEST)


#: Every row, in the table's order.
ROWS: dict[str, Row] = {
    "1": Row("1", "none", LabelScheme(goal_free=True), "n/a", composite=True, paper=PAPER["1"]),
    **{k: Row(k, "image", s, name, es, paper=PAPER[k]) for k, (s, name, es) in _SCHEMES.items()},
    "8": Row("8", "embedding", _SCHEMES["6"][0], _SCHEMES["6"][1], composite=True, paper=PAPER["8"]),
    **{f"{k}e": Row(f"{k}e", "embedding", s, name, es) for k, (s, name, es) in _SCHEMES.items() if k != "6"},
    "6s": Row("6s", "image", _SCHEMES["6"][0], _SCHEMES["6"][1], scene="own"),
    **{f"{k}p": Row(f"{k}p", "image", _SCHEMES[k][0], _SCHEMES[k][1], paper=PAPER[k], learner=STUDY_LEARNER)
       for k in ("2", "6")},
    **{f"{k}c": Row(f"{k}c", "image", _SCHEMES[k][0], _SCHEMES[k][1], paper=PAPER[k],
                    learner=(*STUDY_LEARNER, ("lr_schedule", "cosine"))) for k in ("2", "6")},
    **{f"{k}r": Row(f"{k}r", "image", _SCHEMES[k][0], _SCHEMES[k][1], paper=PAPER[k],
                    learner=(*STUDY_LEARNER, *REFIT)) for k in ("2", "6")},
    "1g": Row("1g", "none", LabelScheme(goal_free=True), "n/a", learner=GRASP_CRITIC),
    **{f"{k}g": Row(f"{k}g", "image", _SCHEMES[k][0], _SCHEMES[k][1], paper=PAPER[k],
                    learner=(*STUDY_LEARNER, *REFIT, *GRASP_CRITIC)) for k in ("2", "6")},
    **{f"{k}t": Row(f"{k}t", "image", _SCHEMES[k][0], _SCHEMES[k][1], paper=PAPER[k],
                    learner=(*STUDY_LEARNER, *REFIT, *CRITIC_AT_TEST)) for k in ("2", "6")},
    "1u": Row("1u", "none", LabelScheme(goal_free=True), "n/a", composite=True, paper=PAPER["1"],
              learner=_u_learner(LabelScheme(goal_free=True), "none")),
    **{f"{k}u": Row(f"{k}u", "image", s, name, es, paper=PAPER[k], learner=_u_learner(s, "image"))
       for k, (s, name, es) in _SCHEMES.items()},
    "8u": Row("8u", "embedding", _SCHEMES["6"][0], _SCHEMES["6"][1], composite=True, paper=PAPER["8"],
              learner=_u_learner(_SCHEMES["6"][0], "embedding")),
    # Row 8u collecting with the grasp critic's candidates (all of them, cycled to 64) instead of the depth planner's
    # jittered proposals: the critic learns on the actions it chooses among (issue 49).
    "8k": Row("8k", "embedding", _SCHEMES["6"][0], _SCHEMES["6"][1], composite=True, paper=PAPER["8"],
              learner=(*_u_learner(_SCHEMES["6"][0], "embedding"), ("proposer", "critic"), ("n_proposals", 64))),
    "7f": Row("7f", "image", *_SCHEMES["7"], paper=PAPER["7"],
              learner=(*_u_learner(_SCHEMES["7"][0], "image"), *FAST_LEARNER)),
}
#: The paper's rows, and rows 2-7's schemes with phi_o(g) conditioning (row 6's is row 8).
TABLE_ROWS = ["1", "2", "3", "4", "5", "6", "7", "8"]
LABEL_ROWS = ["2e", "3e", "4e", "5e", "7e"]


def row(key: str) -> Row:
    """The row named ``key``.

    Raises:
        ValueError: no such row.
    """
    if key not in ROWS:
        raise ValueError(f"row {key!r}: expected one of {list(ROWS)}")
    return ROWS[key]


def iter_rows(keys: str | Sequence[str]) -> Iterator[Row]:
    """Rows from ``"1,6,8"`` or a list of keys (each checked)."""
    parts = keys.split(",") if isinstance(keys, str) else list(keys)
    for key in parts:
        yield row(key.strip())


__all__ = ["CRITIC_AT_TEST", "FAST_LEARNER", "GRASP_CRITIC", "LABEL_ROWS", "PAPER", "PAPER_COMPOSITE", "REFIT",
           "REFIT_LONG", "ROWS", "STUDY_LEARNER", "TABLE_ROWS", "U_ROWS", "Row", "iter_rows", "row"]
