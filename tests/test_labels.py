"""The paper's labelling rules (``g2v_sb3.reward.labels``): which tuples a grasp makes and their rewards, by hand,
and one vocabulary for the relabeling buffer's keyword arguments and Algorithm 1's settings."""

from __future__ import annotations

import numpy as np
import pytest

from g2v_sb3.reward.labels import Label, LabelScheme

C, P, A = Label.COMMANDED, Label.POSTHOC, Label.AUXILIARY


@pytest.mark.parametrize(("scheme", "held", "expected"), [
    # nothing held: only the commanded goal, reward 0, under every goal-conditioned scheme
    (LabelScheme(pl=True), False, {C}),
    (LabelScheme(pl=True, es=True, aux="es"), False, {C}),
    # a hold: PL names the outcome; without ES nothing says whether the commanded goal was reached
    (LabelScheme(pl=True), True, {P}),
    (LabelScheme(pl=True, aux="zero"), True, {P, A}),
    (LabelScheme(pl=True, es=True), True, {P, C}),
    (LabelScheme(es=True, oracle=True), True, {C}),
    (LabelScheme(pl=True, es=True, aux="es"), True, {P, C, A}),
    (LabelScheme(goal_free=True), True, {C}),
    (LabelScheme(goal_free=True), False, {C}),
])
def test_which_tuples_a_grasp_makes(scheme: LabelScheme, held: bool, expected: set[Label]) -> None:
    assert set(scheme.labels_of(held, has_goal=True, has_other=True)) == expected
    row = scheme.available(np.array([held]))[0]
    assert {Label(i) for i in np.flatnonzero(row)} == expected


def test_no_goal_or_no_other_goal_means_no_such_tuple_and_the_order_is_the_papers() -> None:
    scheme = LabelScheme(pl=True, es=True, aux="es")
    assert scheme.labels_of(True, has_goal=True, has_other=True) == [P, C, A]
    assert scheme.labels_of(True, has_goal=True, has_other=False) == [P, C]
    assert scheme.labels_of(False, has_goal=False, has_other=True) == []
    held = np.array([True, True, False])
    assert scheme.available(held, has_goal=np.array([True, False, True]), has_other=False).tolist() == [
        [True, True, False], [False, True, False], [True, False, False]]


def test_rewards_by_hand() -> None:
    labels = np.array([P, C, A, C, A, C])
    held = np.array([True, True, True, False, False, True])
    score = np.array([np.nan, 0.7, 0.2, 0.9, 0.9, np.nan], np.float32)
    # PL 1; ES the score; Aux the score; nothing held: 0 whatever the score
    es_aux = LabelScheme(pl=True, es=True, aux="es").rewards(labels[:5], held[:5], score[:5])
    assert es_aux == pytest.approx([1.0, 0.7, 0.2, 0.0, 0.0])
    # Aux(0): the auxiliary goal gets 0 whatever it scored
    aux0 = LabelScheme(pl=True, aux="zero").rewards(labels[:3], held[:3], score[:3])
    assert aux0.tolist() == [1.0, 0.0, 0.0]
    assert LabelScheme(goal_free=True).rewards(np.array([C, C]), np.array([True, False]), score[:2]).tolist() == [
        1.0, 0.0]
    assert es_aux.dtype == np.float32
    assert LabelScheme(pl=True).rewards(np.array([P]), np.array([True]), np.array([np.nan])).dtype == np.float64


def test_the_buffers_keyword_arguments_name_algorithm_1s_schemes() -> None:
    """The paper's rows as GoalRelabelingReplayBuffer is configured and as Algorithm 1 is: one scheme each."""
    assert LabelScheme.from_flags(("pl",)) == LabelScheme(pl=True)
    assert LabelScheme.from_flags(("pl", "aux"), aux_reward="zero") == LabelScheme(pl=True, aux="zero")
    assert LabelScheme.from_flags(("pl", "es")) == LabelScheme(pl=True, es=True)
    assert LabelScheme.from_flags(("pl", "aux", "es")) == LabelScheme(pl=True, es=True, aux="es")
    assert LabelScheme.from_flags(("pl",), oracle=True) == LabelScheme(pl=True, es=True, oracle=True)
    assert LabelScheme.from_flags((), oracle=True) == LabelScheme(es=True, oracle=True)
    assert LabelScheme.from_flags(("pl", "aux", "es")).name == "PL + Aux + ES"
    assert LabelScheme(pl=True, es=True, oracle=True).name == "PL + ES (oracle)"
    assert LabelScheme(pl=True, aux="es").needs_similarity and not LabelScheme(pl=True, aux="zero").needs_similarity
    assert not LabelScheme(pl=True, es=True, oracle=True).needs_similarity


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"aux": "half"}, "aux='half'"),
    ({"pl": True, "es": True, "goal_free": True}, "goal_free=True with"),
    ({"pl": True, "oracle": True}, "oracle=True without es"),
    ({"aux": "zero"}, "neither pl nor es"),
    ({"pl": 1}, "pl=1: expected True or False"),
])
def test_inconsistent_schemes_are_refused(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        LabelScheme(**kwargs)


@pytest.mark.parametrize(("args", "match"), [
    ((("pl", "pl"),), "distinct names"),
    (("pl",), "expected a sequence of names"),
    ((("pl", "her"),), "distinct names"),
    ((("pl", "es"), "es", True), "drop 'es'"),
    ((("aux",),), "without oracle"),
    ((("pl", "aux"), "one"), "aux_reward='one'"),
])
def test_bad_buffer_flags_are_refused(args: tuple, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        LabelScheme.from_flags(*args)
