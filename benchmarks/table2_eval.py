r"""Table 2's evaluations of policies outside its rows, each on the rows' own evaluation trials, paired trial by trial.

Every Table 2 row is evaluated on the same bins with the same goals (300 trials a split), so any policy evaluated
on them pairs with every row. Subcommands (:mod:`benchmarks.table2` holds their code):

- ``shipped``: the shipped policies (``InstanceGraspPolicy.pretrained(name)``) with a cached row's settings (default
  today's row 8u: ``physics="fast"``), paired with its trials. Writes ``shipped_policies.json``.
- ``localiser``: grasp2vec's localisation alone (``LocalisingGrasper``'s first grasp: no learning, no retry) on a
  preset's trials, every cell. Writes ``table2_localiser.json`` and its trials under ``table2_localiser/``; the
  report pairs the rows with it (``localiser_<physics>_<embedding>``).
- ``hold-weight``: a row's saved policy choosing by ``log Q + w log P(hold)``, ``w`` tuned on bins apart from the
  evaluation's. Writes ``hold_weight.json``.
- ``rule``: a row's saved critic choosing by a choice rule (a gate on Q and the goal's heatmap, then the likeliest
  hold; :mod:`g2v_sb3.instance.choice`) among all of the grasp critic's candidates, the rule tuned on bins of their
  own (``benchmarks/studies/choice_rules.py``). Writes ``choice_rule.json``.
- ``proposers``: a row's saved critic choosing among another proposer's grasps (the grasp-success critic's ranked
  candidates, or the depth planner's). Writes ``proposer_swap.json``.
- ``refit``: a finished run's store (its chunks) refitted with other refit settings. Writes ``refit_run.json``.
- ``headline``: the two the front page quotes, ``shipped`` (the default policy) then ``localiser``, on today's table
  (``g2v-bench run table2_eval``).

Each writes its JSON (a run replaces the one of the same settings) beside the table it pairs with (``--results``
wins; ``--out`` names the file): ``benchmarks/results`` for today's table (``cpu10k``), ``benchmarks/studies/results``
for the older ones. Each evaluation's trials are kept in a folder named like the JSON (a run that stops loses
nothing it evaluated; a rerun reads them back).

Usage:
    python benchmarks/table2_eval.py headline
    python benchmarks/table2_eval.py shipped --names row8_fast,raw_10k
    python benchmarks/table2_eval.py localiser --planner depth --trials 100
    python benchmarks/table2_eval.py hold-weight benchmarks/results/ablation_cpu10k/row_8u --n-proposals 64 \
        --save g2v_sb3/weights/row8_fast.pt            # the shipped row8_fast (trials read back)
    python benchmarks/table2_eval.py hold-weight benchmarks/studies/results/ablation_cpu10k_paper44/row_7u --weights 1
    python benchmarks/table2_eval.py rule benchmarks/results/ablation_cpu10k/row_8u \
        --tuned benchmarks/studies/results/choice_rules_ablation_cpu10k_row_8u.json
    python benchmarks/table2_eval.py proposers benchmarks/studies/results/ablation_cpu3k/row_6r --proposer critic
    python benchmarks/table2_eval.py refit out/ablation/cpu10k_paper44/row_6t \
        --row benchmarks/studies/results/ablation_cpu10k_paper44/row_6t --steps 4500
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

if __package__ in (None, ""):  # run as `python benchmarks/table2_eval.py`: `benchmarks` is the checkout's
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks import common  # noqa: E402
from benchmarks.table2 import BadArgument  # noqa: E402

#: Each subcommand's JSON (its stem), as the scripts it replaced named them.
OUTPUTS = {"shipped": "shipped_policies", "localiser": "table2_localiser", "hold-weight": "hold_weight",
           "proposers": "proposer_swap", "refit": "refit_run", "rule": "choice_rule"}
#: The cached row ``shipped`` pairs with by default: today's row 8u.
DEFAULT_ROW = common.RESULTS_DIR / "ablation_cpu10k" / "row_8u"


def _shared(trials: int | None) -> argparse.ArgumentParser:
    """The flags every subcommand takes: ``--trials``, ``--out``, ``--results``."""
    p = argparse.ArgumentParser(add_help=False)
    shown = "the preset's" if trials is None else trials
    p.add_argument("--trials", type=int, default=trials, help=f"trials a split or cell (default: {shown}; at most the "
                   "row's own count)")
    p.add_argument("--out", type=Path, default=None, help="the JSON (default: the subcommand's in --results)")
    p.add_argument("--results", type=Path, default=None, metavar="DIR",
                   help="the JSON's folder (default: the one that holds the table it pairs with)")
    return p


def _proposals() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(add_help=False)
    p.add_argument("--n-proposals", type=int, default=None,
                   help="proposals a grasp (default: the policy's own; the grasp critic's ranked candidates, cycled "
                        "where a bin has fewer)")
    return p


def parser() -> tuple[argparse.ArgumentParser, dict[str, argparse.ArgumentParser]]:
    """The command line and its subcommands' parsers (each reports its own errors)."""
    from benchmarks.table2.policies import TUNING_WORKER
    from g2v_sb3.instance.critic import DEFAULT_POLICY, PRETRAINED_POLICIES, PROPOSERS
    from g2v_sb3.instance.localise import PLANNERS

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawTextHelpFormatter)
    sub = p.add_subparsers(dest="command", required=True, metavar="{headline,shipped,localiser,hold-weight,"
                           "rule,proposers,refit}")
    subs: dict[str, argparse.ArgumentParser] = {}
    with_row = argparse.ArgumentParser(add_help=False)
    with_row.add_argument("row", type=Path, help="a cached row's folder (best.pt, result.json, trials_*.json)")

    s = subs["headline"] = sub.add_parser("headline", parents=[_shared(None)],
                                          help="shipped (the default policy), then localiser, on today's table")
    s.add_argument("--workers", type=int, default=2, help="localiser's cells evaluated side by side (processes)")
    s.add_argument("--seed", type=int, default=0, help="the table's seed (default: 0)")

    s = subs["shipped"] = sub.add_parser("shipped", parents=[_shared(300)], help="shipped policies by name")
    s.add_argument("--names", default=DEFAULT_POLICY,
                   help=f"comma-separated shipped policies (of {', '.join(sorted(PRETRAINED_POLICIES))}; 'all')")
    s.add_argument("--row", type=Path, default=DEFAULT_ROW,
                   help="the cached row whose settings (physics, bins) to evaluate with and whose trials to pair "
                        "(default: benchmarks/results/ablation_cpu10k/row_8u)")

    s = subs["localiser"] = sub.add_parser("localiser", parents=[_shared(None)],
                                           help="LocalisingGrasper's first grasp (no learning)")
    s.add_argument("--preset", default="cpu10k", help="the Table 2 preset whose evaluation to run (default: cpu10k)")
    s.add_argument("--planner", default="critic", choices=PLANNERS, help="LocalisingGrasper's planner")
    s.add_argument("--hold-power", type=float, default=1.0, help="the critic planner's exponent on P(hold)")
    s.add_argument("--cells", default="seen,unseen,composite_seen,composite_unseen", help="comma-separated cells")
    s.add_argument("--workers", type=int, default=2, help="cells evaluated side by side (processes)")
    s.add_argument("--seed", type=int, default=0, help="the table's seed (default: 0)")

    s = subs["hold-weight"] = sub.add_parser("hold-weight", parents=[with_row, _shared(300), _proposals()],
                                             help="log Q + w log P(hold), w tuned on bins of their own")
    s.add_argument("--weights", default="0,0.5,1,2", help="comma-separated hold weights to tune among (>= 0); one "
                   "weight: no tuning, it is the chosen one")
    s.add_argument("--tuning-trials", type=int, default=300,
                   help=f"trials on the tuning bins (worker {TUNING_WORKER}'s seeds) a weight")
    s.add_argument("--save", type=Path, default=None,
                   help="also save the policy with the chosen weight here (InstanceGraspPolicy; its meta names the "
                        "row, the weight and the tuning), e.g. g2v_sb3/weights/row8_fast.pt")

    s = subs["rule"] = sub.add_parser("rule", parents=[with_row, _shared(300)],
                                      help="a choice rule among all the grasp critic's candidates")
    s.add_argument("--rule", default=None, help='the rule\'s settings as JSON, e.g. \'{"q_margin": 0.1}\'')
    s.add_argument("--tuned", type=Path, default=None, help="or the best rule of choice_rules.py's JSON")
    s.add_argument("--workers", type=int, default=2, help="splits evaluated side by side (processes)")
    s.add_argument("--save", type=Path, default=None, help="also save the policy with the rule here")
    s.add_argument("--grasp-critic", default=None, metavar="NAME",
                   help="the grasp critic's weights name (default: the shipped grasp_critic_64)")

    s = subs["proposers"] = sub.add_parser("proposers", parents=[with_row, _shared(300), _proposals()],
                                           help="a row's critic among another proposer's grasps")
    s.add_argument("--proposer", default="critic", choices=PROPOSERS)
    s.add_argument("--splits", default="seen,unseen", help="comma-separated, of seen and unseen")

    s = subs["refit"] = sub.add_parser("refit", parents=[_shared(300)], help="a finished run's store refitted")
    s.add_argument("run", type=Path, help="a finished run folder (config.json, chunks/)")
    s.add_argument("--row", type=Path, required=True, help="the cached row of that run (result.json, trials)")
    s.add_argument("--steps", type=int, required=True, help="the refit's steps")
    s.add_argument("--lr", type=float, default=None, help="the refit's first rate (default: the run's)")
    s.add_argument("--sample-seed", type=int, default=0,
                   help="which minibatch sequence (0: the learner's own generator, as a fresh run draws it)")
    s.add_argument("--rng-state", type=Path, default=None,
                   help="start the minibatch generator from this file's 'rng' (a run's refit_rng.pt, kept as its "
                        "refit starts, or a state.pt saved before it)")
    s.add_argument("--threads", type=int, default=2, help="torch threads of the refit")
    s.add_argument("--set", nargs="+", default=[], metavar="KEY=VALUE",
                   help="other LoopConfig settings of the refit, VALUE as JSON (e.g. precision='\"bfloat16\"' "
                        "goal_image_size=32)")
    s.add_argument("--save", type=Path, default=None, help="also save the refitted policy here (InstanceGraspPolicy)")
    s.add_argument("--wait-row", type=float, default=0.0, metavar="SECONDS",
                   help="wait up to this long for the row's trials (a row still evaluating beside this refit)")
    return p, subs


def _folder(args: argparse.Namespace) -> Path:
    """Where the subcommand's JSON goes: ``--results``, else the folder of the table it pairs with."""
    from benchmarks.ablation_report import preset_results
    from benchmarks.table2.pairing import beside

    if args.results is not None:
        return Path(args.results)
    if args.command in ("localiser", "headline"):
        return preset_results(getattr(args, "preset", "cpu10k"))
    return beside(args.row)


def headline(args: argparse.Namespace) -> dict[str, Any]:
    """``shipped`` (the default policy on today's row 8u) then ``localiser`` (today's preset), with the trials,
    results folder and seed given; returns both summaries.
    """
    shared = ([] if args.trials is None else ["--trials", str(args.trials)]) + (
        [] if args.results is None else ["--results", str(args.results)])
    return {"shipped": main(["shipped", *shared]),
            "localiser": main(["localiser", *shared, "--workers", str(args.workers), "--seed", str(args.seed)])}


def parse_args(argv: list[str] | None = None) -> tuple[argparse.Namespace, argparse.ArgumentParser]:
    """The command line, with ``--out`` resolved (:func:`_folder`), and the subcommand's parser (for its errors)."""
    p, subs = parser()
    args = p.parse_args(argv)
    if args.command in OUTPUTS and args.out is None:
        args.out = common.results_path(OUTPUTS[args.command], _folder(args))
    return args, subs[args.command]


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Parse the command line and run the subcommand; returns what it wrote."""
    from benchmarks.table2.localiser import localiser
    from benchmarks.table2.policies import hold_weight, proposers, shipped
    from benchmarks.table2.refit import refit
    from benchmarks.table2.rule import rule_eval

    args, sub = parse_args(argv)
    run: dict[str, Callable[[argparse.Namespace], dict[str, Any]]] = {
        "headline": headline, "shipped": shipped, "localiser": localiser, "hold-weight": hold_weight,
        "rule": rule_eval, "proposers": proposers, "refit": refit}
    try:
        return run[args.command](args)
    except BadArgument as e:
        sub.error(str(e))
        raise  # unreachable: error() exits


if __name__ == "__main__":
    main()
