"""Named, frozen simulator variants: the suite a policy is judged on.

A policy that wins only on the simulator its authors tuned says little. The
suite ``v1`` holds the default simulator and variants that take away or
weaken the cue sayhi's own simulator gives openers (the brief mouth
movements, docs/simulator.md), move the difficulty, turn the tablet on, or
change who opens. Each variant lists its simulator knobs, the seed of its
training dataset, DEVELOPMENT seeds (free to look at while working) and
held-out TEST seeds (for the figures that are reported; never for tuning).

The table is frozen: :data:`SUITE_FINGERPRINT` is a hash of it, and a test
fails when a variant changes without a new :data:`SUITE_VERSION`.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, field, replace

from sayhi.errors import ConfigError

__all__ = ["Variant", "SUITES", "SUITE_VERSION", "SUITE_FINGERPRINT", "variant",
           "variant_options", "suite_fingerprint"]  # fmt: skip

#: Training dataset, development and test seeds shared by the variants of v1
#: (the same seeds under other knobs: differences between variants are paired).
_TRAIN = (4101,)
_DEV = (1, 2, 3)  # the held-out seeds of earlier rounds: the README's figures came from these
_TEST = (7101, 7102, 7103)


@dataclass(frozen=True)
class Variant:
    """One simulator variant of a suite.

    ``behaviour`` overrides fields of :class:`~sayhi.simulate.Behaviour`;
    ``user_opens_share`` is the share of visitor openers.
    """

    name: str
    description: str
    behaviour: dict = field(default_factory=dict)
    user_opens_share: float = 0.59
    train_seeds: tuple[int, ...] = _TRAIN
    n_train: int = 201
    dev_seeds: tuple[int, ...] = _DEV
    test_seeds: tuple[int, ...] = _TEST
    n_per_test_seed: int = 60


def _v(name: str, description: str, **kw) -> Variant:
    return Variant(name, description, **kw)


SUITE_VERSION = "v1"
SUITES: dict[str, dict[str, Variant]] = {
    "v1": {v.name: v for v in (
        _v("default", "the default simulator"),
        _v("no-cue", "no opener shows the brief mouth movements (the speech-onset ramp stays)",
           behaviour={"cue_rate": (0.0, 0.0)}),
        _v("weak-cue", "the brief mouth movements at half the rate and half the amplitude",
           behaviour={"cue_rate": (0.5, 1.25), "cue_amp": (0.025, 0.11)}),
        _v("late-cue", "the brief mouth movements only in the last second before the first word",
           behaviour={"cue_last_s": 1.0}),
        _v("tablet", "visitors read the robot's tablet (read_share 0.25 / 0.7 / 0.05)",
           behaviour={"read_share": (0.25, 0.7, 0.05)}),
        _v("separation-0.4", "openers differ half as much (separation 0.4)",
           behaviour={"separation": 0.4}),
        _v("separation-0.6", "separation 0.6", behaviour={"separation": 0.6}),
        _v("openers-40", "40 % of the visitors open", user_opens_share=0.40),
        _v("openers-75", "75 % of the visitors open", user_opens_share=0.75),
    )},
}  # fmt: skip


def suite_fingerprint(suite: str = SUITE_VERSION) -> str:
    """A short hash of a suite's table (knobs and seeds of every variant)."""
    table = [asdict(v) for v in SUITES[suite].values()]
    return hashlib.sha256(json.dumps(table, sort_keys=True).encode()).hexdigest()[:12]


#: What the table of :data:`SUITE_VERSION` hashed to when it was frozen.
SUITE_FINGERPRINT = "499890faf96b"


def variant(name: str, suite: str = SUITE_VERSION) -> Variant:
    """The named variant; ConfigError naming the known ones otherwise."""
    if suite not in SUITES:
        raise ConfigError(f"unknown suite {suite!r}; known: {', '.join(SUITES)}")
    if name not in SUITES[suite]:
        raise ConfigError(f"unknown variant {name!r} of suite {suite}; known: "
                          f"{', '.join(SUITES[suite])}")  # fmt: skip
    return SUITES[suite][name]


def variant_options(v: Variant, seed: int, n: int, n_test: int = 1, **overrides):
    """SimulationOptions of variant ``v`` for one dataset; ``overrides`` (Behaviour
    fields, or ``user_opens_share``) replace the variant's own knobs where not None."""
    from sayhi.simulate import Behaviour, SimulationOptions

    given = {k: x for k, x in overrides.items() if x is not None}
    share = given.pop("user_opens_share", v.user_opens_share)
    try:
        behaviour = replace(Behaviour(), **{**v.behaviour, **given})
    except TypeError as exc:
        raise ConfigError(f"variant {v.name}: unknown simulator knob ({exc})") from exc
    opts = SimulationOptions(n_interactions=n, n_test=n_test, seed=seed,
                             user_opens_share=share, behaviour=behaviour)  # fmt: skip
    opts.check()
    return opts


def _knobs(v: Variant) -> str:
    knobs = [f"{k}={x}" for k, x in v.behaviour.items()]
    if v.user_opens_share != Variant("", "").user_opens_share:
        knobs.append(f"user_opens_share={v.user_opens_share}")
    return ", ".join(knobs) or "–"


def variants_markdown(suite: str = SUITE_VERSION) -> str:
    """The suite's table as Markdown (docs/simulator.md holds it verbatim)."""
    rows = ["| variant | what changes | knobs | training seed (interactions) | development seeds "
            "| TEST seeds (× interactions) |", "|---|---|---|---|---|---|"]  # fmt: skip
    for v in SUITES[suite].values():
        rows.append(f"| {v.name} | {v.description} | {_knobs(v)} | {v.train_seeds[0]} "
                    f"({v.n_train}) | {', '.join(map(str, v.dev_seeds))} | "
                    f"{', '.join(map(str, v.test_seeds))} (× {v.n_per_test_seed}) |")  # fmt: skip
    return "\n".join(rows)
