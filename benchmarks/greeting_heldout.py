"""The type classifier on first utterances it never saw: type heard and the reply's language.

Usage::

    PYTHONPATH=src python benchmarks/greeting_heldout.py [--data CSV] [--model JSON]
        [--locale de-DE] [--errors]

Scores ``choose_greeting`` with the shipped model (or ``--model``) on
``tests/models/data/first_utterances.csv`` (or ``--data``, columns
``text,type,language,kind``): an utterance is right when the greeting type heard
and the language of the robot's reply are both right. Prints the accuracy with
its 95% Wilson interval, the type and language accuracies, and the figure per
kind; ``--errors`` lists the utterances it got wrong.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from sayhi.models._greeting_data import read_first_utterances
from sayhi.models.greeting import evaluate_replies, load_greeting_classifier

HELD_OUT = (
    Path(__file__).resolve().parents[1] / "tests" / "models" / "data" / "first_utterances.csv"
)


def wilson(p: float, n: int) -> str:
    """The 95% Wilson score interval of a proportion ``p`` of ``n``."""
    from scipy.stats import binomtest

    ci = binomtest(round(p * n), n).proportion_ci(method="wilson")
    return f"[{ci.low:.1%}, {ci.high:.1%}]"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=HELD_OUT)
    parser.add_argument("--model", type=Path, default=None)
    parser.add_argument("--locale", default="de-DE")
    parser.add_argument("--errors", action="store_true")
    args = parser.parse_args()
    e = evaluate_replies(
        load_greeting_classifier(args.model), read_first_utterances(args.data), args.locale
    )
    print(f"{args.data.name}: {e.n} utterances, locale {e.locale}")
    print(f"  type and reply language right: {e.accuracy:.1%} {wilson(e.accuracy, e.n)}")
    print(f"  type right: {e.type_accuracy:.1%}; reply language right: {e.language_accuracy:.1%}")
    for kind, (right, n) in sorted(e.by_kind.items()):
        print(f"  {kind:>17}: {right}/{n}")
    if args.errors:
        print("errors (utterance, true type, predicted, true language, reply):")
        for row in e.errors:
            print("  " + "\t".join(repr(v) if i == 0 else v for i, v in enumerate(row)))


if __name__ == "__main__":
    main()
