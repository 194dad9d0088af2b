"""Decision rules side by side on the same interactions, with intervals (pure).

A *rule* here is anything that gives each interaction its decided actions
(str, N): a policy run as deployed, a baseline. :func:`compare` scores every
rule on the same interactions (one or several datasets), bootstraps every
figure, and takes paired differences against a reference rule.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from sayhi.evaluate._bootstrap import (
    bootstrap_figures,
    concat_records,
    paired_difference,
    score_rule,
)
from sayhi.schema import LABELS
from sayhi.timing import ConductOptions, conducted_states, session_start_frame

__all__ = [
    "policy_runs",
    "station_runs",
    "compare",
    "comparison_rows",
    "standard_rules",
    "kfold_comparison",
    "HEADLINE",
]

#: The figures a comparison table shows, in order (event metrics first).
HEADLINE = ("collision_rate", "ready_rate", "median_lead_s", "median_delay_s", "greeted_2s_rate",
            "missed_rate",
            "macro_f1", "accuracy", "listen_recall", "speak_recall")  # fmt: skip
_NAMES = np.asarray(LABELS, dtype=object)


def policy_runs(policy, interactions: Sequence) -> tuple[dict, dict]:
    """Run a policy over interactions as deployed (a fresh visitor each).

    Returns ``(acted, raw)``: per interaction id the actions after the
    policy's own decision rule, and the plain argmax of its scores.
    """
    acted, raw = {}, {}
    for inter in interactions:
        if hasattr(policy, "run"):
            run = policy.run(inter.features)
            actions, scores = run.actions, run.scores
        else:  # any Policy: step through the frames
            policy.reset()
            decisions = [policy.step(row) for row in inter.features]
            actions = np.array([LABELS.index(d.action) for d in decisions])
            scores = np.stack([d.scores for d in decisions])
        acted[inter.interaction_id] = _NAMES[actions]
        raw[inter.interaction_id] = _NAMES[np.argmax(scores, axis=1)]
    return acted, raw


class _Frames:
    """The frames of an interaction from ``start`` on (what a session's policy sees)."""

    def __init__(self, interaction_id: str, features: np.ndarray):
        self.interaction_id, self.features = interaction_id, features


def _conducted(inter, actions, decides_greeting: bool, options: ConductOptions,
               start: int | None) -> np.ndarray:  # fmt: skip
    utterance = inter.utterance_frame if inter.opener == "user" else None
    return conducted_states(actions, inter.detected.any(axis=1), start=start, options=options,
                            decides_greeting=decides_greeting, utterance_frame=utterance)  # fmt: skip


def station_runs(policy, interactions: Sequence,
                 options: ConductOptions = ConductOptions()) -> tuple[dict, dict]:  # fmt: skip
    """What the station (``sayhi run``) does with a policy over each interaction.

    The session opens a few frames after the visitor is seen
    (:func:`~sayhi.timing.session_start_frame`); the policy is reset there and
    steps through the rest; the station's rules (:class:`~sayhi.timing.Conduct`)
    turn its decisions into what the robot does per frame: ``wait``, ``listen``
    (listening), ``speak`` (greeted). A user-opened interaction's visitor
    talks from their recorded first word on.

    Returns ``(acted, raw)`` as :func:`policy_runs` does: per interaction id,
    the robot's states from the policy's own decisions, and from the plain
    argmax of its scores (under the same rules, no own greeting deadline).
    """
    acted, raw = {}, {}
    decides = bool(getattr(policy, "decides_greeting", False))
    for inter in interactions:
        iid, n = inter.interaction_id, len(inter)
        start = session_start_frame(inter.detected.any(axis=1), options.confirm_frames)
        a, r = np.full(n, "wait", dtype=object), np.full(n, "wait", dtype=object)
        if start is not None:
            ran_a, ran_r = policy_runs(policy, [_Frames(iid, inter.features[start:])])
            a[start:], r[start:] = ran_a[iid], ran_r[iid]
        acted[iid] = _conducted(inter, a, decides, options, start)
        raw[iid] = _conducted(inter, r, False, options, start)
    return acted, raw


def compare(datasets: dict[str, Sequence], rules: dict[str, Callable], reference: str,
            n_boot: int = 1000, seed: int = 0) -> dict:  # fmt: skip
    """Score rules on the interactions of each dataset; figures, intervals, paired differences.

    Parameters
    ----------
    datasets : dict
        Dataset name -> its (held-out) interactions.
    rules : dict
        Rule name -> ``f(dataset_name, interactions) -> {interaction_id: actions}``.
    reference : str
        The rule the others are compared with (paired).

    Returns
    -------
    dict
        JSON-ready: ``{"datasets": {name: n}, "rules": {rule: {figure: interval}},
        "vs_reference": {rule: {figure: interval of the difference}}}``.
    """
    records = {}
    for name, rule in rules.items():
        parts = [score_rule(inters, rule(d, inters), dataset=d) for d, inters in datasets.items()]
        records[name] = concat_records(parts)
    out = {"datasets": {d: len(i) for d, i in datasets.items()}, "reference": reference,
           "n_boot": n_boot, "rules": {}, "vs_reference": {}}  # fmt: skip
    for name, rec in records.items():
        out["rules"][name] = {
            k: v.to_json() for k, v in bootstrap_figures(rec, n_boot, seed).items()
        }
        if name != reference:
            diff = paired_difference(rec, records[reference], n_boot, seed)
            out["vs_reference"][name] = {k: v.to_json() for k, v in diff.items()}
    return out


def _fmt(iv: dict, figure: str, signed: bool = False) -> str:
    if iv["value"] is None:
        return "–"
    if isinstance(iv["value"], str) or isinstance(iv["low"], str):  # "never" (a missed greeting)
        return iv["value"] if isinstance(iv["value"], str) else f"{iv['value']:.1f} [.., never]"
    seconds = figure.endswith("_s")
    f = (lambda x: f"{x:+.1f}" if signed else f"{x:.1f}") if seconds else (
        lambda x: f"{100 * x:+.1f}" if signed else f"{100 * x:.1f}")  # fmt: skip
    if iv["low"] is None:
        return f(iv["value"])
    return f"{f(iv['value'])} [{f(iv['low'])}, {f(iv['high'])}]"


def comparison_rows(result: dict, figures: Sequence[str] = HEADLINE) -> tuple[list, list]:
    """Columns and rows of a comparison table (rates in %, times in s, 95 % intervals).

    Rows ``Δ name`` are paired differences against the reference rule.
    """
    cols = ["rule", *[f.replace("_rate", "").replace("_s", " (s)").replace("_", " ")
                      for f in figures]]  # fmt: skip
    rows = [[name, *[_fmt(figs[f], f) for f in figures]] for name, figs in result["rules"].items()]
    for name, figs in result["vs_reference"].items():
        rows.append([f"Δ {name}",
                     *[_fmt(figs[f], f, signed=True) for f in figures]])  # fmt: skip
    return cols, rows


def standard_rules(policies: dict, train: Sequence | None = None,
                   station: ConductOptions | None = None) -> dict[str, Callable]:  # fmt: skip
    """Rules for :func:`compare`: each policy as deployed, its classifier's argmax where it
    differs, the Furhat rule and, given training interactions, the shortcut baselines.

    ``station``: score what the station does with each (:func:`station_runs`;
    a baseline's actions go through the same rules); None: the paper's
    assumption (greet at the first ``speak``, listen while ``listen``).
    """
    from sayhi.evaluate._baselines import ShortcutBaseline, furhat_rule

    cache: dict = {}

    def runs(name, d, inters):
        if (name, d) not in cache:
            run = policy_runs if station is None else (
                lambda p, i: station_runs(p, i, station))  # fmt: skip
            cache[(name, d)] = run(policies[name], inters)
        return cache[(name, d)]

    def frame_rule(rule):
        if station is None:
            return rule
        return lambda d, inters: {i.interaction_id: _conducted(i, acts, False, station, None)
                                  for i, acts in zip(inters, rule(d, inters).values(),
                                                     strict=True)}  # fmt: skip

    rules: dict[str, Callable] = {}
    for name, policy in policies.items():
        rules[name] = lambda d, inters, name=name: runs(name, d, inters)[0]
        if hasattr(policy, "rule"):  # a commit rule: show its classifier alone too
            rules[f"{name}, no commit rule"] = (
                lambda d, inters, name=name: runs(name, d, inters)[1])  # fmt: skip
    rules["Furhat rule (< 1 m)"] = frame_rule(lambda d, inters: {
        i.interaction_id: furhat_rule(i.features, 1.0) for i in inters})  # fmt: skip
    if train is not None:
        for with_time in (False, True):
            base = ShortcutBaseline(with_time).fit(train)
            rules[base.name] = frame_rule(lambda d, inters, base=base: {
                i.interaction_id: base.actions(i.features) for i in inters})  # fmt: skip
    return rules


def kfold_comparison(interactions: Sequence, folds: int, policy_options=None,
                     n_boot: int = 1000, seed: int = 0,
                     progress: Callable[[str], None] = print) -> dict:  # fmt: skip
    """Grouped k-fold over one dataset: sayhi's policy and the baselines, refitted per fold.

    Each fold's interactions are held out in turn; sayhi's policy (its commit
    rule tuned on folds of the rest) and the shortcut baselines are trained
    on the other folds and scored on it. Figures are means over the folds
    with bootstrap intervals (resampled within each fold); the paper's
    pipeline is not refitted (its BlockRNN takes minutes per fit).
    """
    from sayhi.evaluate._policy_training import PolicyOptions, grouped_folds, train_policy

    policy_options = policy_options or PolicyOptions()
    policy_options.check()
    interactions = list(interactions)
    parts = grouped_folds(interactions, folds, seed)
    held, rules_by_fold = {}, {}
    for k, idx in enumerate(parts):
        name = f"fold {k + 1}"
        test = [interactions[j] for j in idx]
        keep = set(idx.tolist())
        train = [i for j, i in enumerate(interactions) if j not in keep]
        progress(f"{name} of {folds}: training sayhi's policy on {len(train)} interactions")
        policy, _ = train_policy(train, policy_options, progress=lambda m: None)
        held[name] = test
        rules_by_fold[name] = standard_rules({"sayhi policy": policy}, train)
    names = list(next(iter(rules_by_fold.values())))
    rules = {r: (lambda d, inters, r=r: rules_by_fold[d][r](d, inters)) for r in names}
    return compare(held, rules, "sayhi policy", n_boot, seed)
