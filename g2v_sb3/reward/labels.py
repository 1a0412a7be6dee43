"""The paper's labelling rules (section 4), in one vocabulary for the relabeling buffer and for Algorithm 1.

A grasp commanded with goal ``g`` (the goal set's image of some object), whose outcome image is ``o`` when the
gripper held something, stands for up to three labelled tuples, one per :class:`Label`:

- :attr:`Label.COMMANDED`, the goal ``g`` itself: reward 0 when nothing was held; after a hold, ``g``'s score
  against ``o`` when the scheme scores it (``es``), and no tuple otherwise (nothing says whether ``o`` shows ``g``);
- :attr:`Label.POSTHOC` (PL), after a hold: the outcome ``o`` as the goal, reward 1;
- :attr:`Label.AUXILIARY` (Aux), after a hold: another goal ``g'`` of the set, reward its score against ``o``
  (``aux="es"``) or 0 (``aux="zero"``, the paper's Aux(0)).

A *score* is what the caller measured of a goal against the outcome, in reward units: a cosine of unit embeddings
(grasp2vec's ``phi_o``, an autoencoder's), possibly clipped or thresholded, or, with ``oracle=True``, 1 or 0 from
the simulation's identities (the paper's upper-bound baseline). The rules below decide which tuples exist and
which reward each gets from the score; they never compute one.

Example (the paper's PL + ES, a grasp that held something, the commanded goal scored 0.8):
    >>> import numpy as np
    >>> scheme = LabelScheme(pl=True, es=True)
    >>> scheme.labels_of(held=True, has_goal=True, has_other=True)
    [<Label.POSTHOC: 1>, <Label.COMMANDED: 0>]
    >>> scheme.rewards(np.array([Label.POSTHOC, Label.COMMANDED]), np.array([True, True]), np.array([np.nan, 0.8]))
    array([1. , 0.8])
    >>> LabelScheme.from_flags(("pl", "aux"), aux_reward="zero").name
    'PL + Aux(0)'
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from enum import IntEnum

import numpy as np

#: The relabeling schemes, by the paper's abbreviations (the buffer's ``schemes=`` names).
SCHEMES = ("pl", "es", "aux")
#: What an auxiliary goal is rewarded with: its score (``"es"``) or 0 (``"zero"``, Aux(0)).
AUX_REWARDS = ("es", "zero")


class Label(IntEnum):
    """Which goal a labelled tuple carries."""

    COMMANDED = 0  #: the goal the grasp was commanded with
    POSTHOC = 1  #: the grasp's own outcome (PL)
    AUXILIARY = 2  #: another goal of the goal set (Aux)


#: The order in which :meth:`LabelScheme.labels_of` lists a grasp's labels.
LABEL_ORDER = (Label.POSTHOC, Label.COMMANDED, Label.AUXILIARY)


@dataclass(frozen=True)
class LabelScheme:
    """How a grasp is labelled: which of the paper's rules apply.

    Attributes:
        pl: posthoc labeling: after a hold, the outcome image is a goal reached (reward 1).
        es: after a hold, the commanded goal is labelled with its score against the outcome (embedding
            similarity; with ``oracle``, the true identity).
        aux: after a hold, an auxiliary goal of the set is labelled: ``"es"`` (its score) or ``"zero"`` (Aux(0));
            None: no auxiliary tuple.
        oracle: scores come from the simulation's identities (1 when the goal's object was lifted), not from an
            embedding: the paper's oracle baseline. Needs ``es``.
        goal_free: indiscriminate grasping: one tuple per grasp, no goal, reward 1 when something was held.

    Raises:
        ValueError: an inconsistent combination (named in the message).
    """

    pl: bool = False
    es: bool = False
    aux: str | None = None
    oracle: bool = False
    goal_free: bool = False

    def __post_init__(self) -> None:
        for name in ("pl", "es", "oracle", "goal_free"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name}={getattr(self, name)!r}: expected True or False")
        if self.aux is not None and self.aux not in AUX_REWARDS:
            raise ValueError(f"aux={self.aux!r}: expected None or one of {AUX_REWARDS}")
        if self.goal_free and (self.pl or self.es or self.aux or self.oracle):
            raise ValueError("goal_free=True with pl/es/aux/oracle: indiscriminate grasping has no goals to label")
        if self.oracle and not self.es:
            raise ValueError("oracle=True without es: the oracle scores the commanded goal; set es=True")
        if not self.goal_free and not (self.pl or self.es):
            raise ValueError("a scheme with neither pl nor es: a grasp that held something would get no label for "
                             "its own goal; set pl and/or es")

    @classmethod
    def from_flags(cls, schemes: Sequence[str], aux_reward: str = "es", oracle: bool = False) -> LabelScheme:
        """The scheme of :class:`~g2v_sb3.reward.relabel.GoalRelabelingReplayBuffer`'s keyword arguments.

        Args:
            schemes: any of :data:`SCHEMES` (``("pl", "es")`` is the paper's PL + ES).
            aux_reward: :data:`AUX_REWARDS`, with ``"aux"``.
            oracle: the commanded goal (and an ``"es"`` auxiliary goal) scored by the true identities; the
                oracle baseline is ``schemes=(), oracle=True``, or ``("pl",)`` with it.

        Raises:
            ValueError: unknown or repeated names, ``"es"`` with ``oracle``, or no label for a hold.
        """
        if isinstance(schemes, str) or not all(isinstance(s, str) for s in schemes):
            raise ValueError(f"schemes={schemes!r}: expected a sequence of names from {SCHEMES}, e.g. ('pl', 'es')")
        chosen = tuple(schemes)
        unknown = sorted(set(chosen) - set(SCHEMES))
        if unknown or len(set(chosen)) != len(chosen):
            raise ValueError(f"schemes={schemes!r}: expected distinct names from {SCHEMES}")
        if aux_reward not in AUX_REWARDS:
            raise ValueError(f"aux_reward={aux_reward!r}: expected one of {AUX_REWARDS}")
        if oracle and "es" in chosen:
            raise ValueError("schemes with 'es' and oracle=True: the oracle already scores the commanded goal from "
                             "the true identities; drop 'es' (the oracle baseline is schemes=(), oracle=True)")
        if not oracle and not {"pl", "es"} & set(chosen):
            raise ValueError(f"schemes={schemes!r} without oracle: a grasp that held something would have no label "
                             "for its own episode; include 'pl' and/or 'es', or set oracle=True")
        return cls(pl="pl" in chosen, es="es" in chosen or bool(oracle),
                   aux=aux_reward if "aux" in chosen else None, oracle=bool(oracle))

    @property
    def needs_similarity(self) -> bool:
        """Scores come from an embedding (ES or an ``"es"`` auxiliary goal without the oracle)."""
        return not self.oracle and (self.es or self.aux == "es")

    @property
    def name(self) -> str:
        """A short name in the paper's abbreviations, e.g. ``"PL + Aux + ES"``; the oracle's is ``"ES (oracle)"``."""
        if self.goal_free:
            return "indiscriminate"
        parts = ["PL"] if self.pl else []
        if self.aux:
            parts.append("Aux" if self.aux == "es" else "Aux(0)")
        if self.es:
            parts.append("ES (oracle)" if self.oracle else "ES")
        return " + ".join(parts)

    def available(self, held: np.ndarray, has_goal: np.ndarray | bool = True,
                  has_other: np.ndarray | bool = True) -> np.ndarray:
        """Which labels each grasp has.

        Args:
            held: ``[N]`` bool, the grasp held something (the gripper's ``grasp_success``).
            has_goal: ``[N]`` bool (or one for all), the grasp was commanded with a goal.
            has_other: ``[N]`` bool (or one), an auxiliary goal exists (the goal set holds another goal).

        Returns:
            ``[N, 3]`` bool, indexed by :class:`Label`. A ``goal_free`` scheme has one :attr:`Label.COMMANDED`
            tuple a grasp whatever its goal (the "no goal").
        """
        held = np.asarray(held, bool).reshape(-1)
        out = np.zeros((held.size, len(Label)), bool)
        if self.goal_free:
            out[:, Label.COMMANDED] = True
            return out
        goal = np.broadcast_to(np.asarray(has_goal, bool), held.shape)
        other = np.broadcast_to(np.asarray(has_other, bool), held.shape)
        out[:, Label.COMMANDED] = goal & (True if self.es else ~held)
        out[:, Label.POSTHOC] = held & self.pl
        out[:, Label.AUXILIARY] = held & other & (self.aux is not None)
        return out

    def labels_of(self, held: bool, has_goal: bool, has_other: bool) -> list[Label]:
        """One grasp's labels, in :data:`LABEL_ORDER`."""
        row = self.available(np.array([held]), has_goal, has_other)[0]
        return [label for label in LABEL_ORDER if row[label]]

    def rewards(self, labels: np.ndarray, held: np.ndarray, score: np.ndarray) -> np.ndarray:
        """Each tuple's reward.

        Args:
            labels: ``[N]`` :class:`Label` values.
            held: ``[N]`` bool, the tuple's grasp held something (for a multi-step episode: *this* step's grasp;
                earlier steps carry reward 0).
            score: ``[N]`` float, the tuple's goal scored against the outcome, in reward units (read where
                ``held`` and the label is scored: a commanded goal under ``es``, an auxiliary goal under
                ``aux="es"``; NaN or anything elsewhere).

        Returns:
            ``[N]``, float32 (float64 for float64 scores).
        """
        labels = np.asarray(labels).reshape(-1)
        held = np.asarray(held, bool).reshape(-1)
        score = np.asarray(score).reshape(-1)
        rewards = np.zeros(labels.shape, np.result_type(score.dtype, np.float32))
        if self.goal_free:
            rewards[held] = 1.0
            return rewards
        rewards[held & (labels == Label.POSTHOC)] = 1.0
        scored = held & (((labels == Label.COMMANDED) & self.es) | ((labels == Label.AUXILIARY) & (self.aux == "es")))
        rewards[scored] = score[scored]
        return rewards


__all__ = ["AUX_REWARDS", "LABEL_ORDER", "SCHEMES", "Label", "LabelScheme"]
