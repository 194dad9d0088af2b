"""Greeting commands: ``sayhi greeting train``, ``evaluate``, ``choose``."""

from __future__ import annotations

import datetime
from pathlib import Path

import typer
from rich.console import Console

from sayhi.cli._app import app

greeting_app = typer.Typer(
    help=(
        "The type classifier: which greeting a visitor used (informal, formal, time of day, "
        "regional; German and English) and what the robot says back."
    ),
    no_args_is_help=True,
)
app.add_typer(greeting_app, name="greeting")

out_console = Console(soft_wrap=True)

_DATA_HELP = "Labelled utterances, CSV text,greeting,language (default: the shipped set)."


@greeting_app.command("train")
def train(
    out: Path = typer.Option(..., "--out", help="Where to write the model (JSON)."),
    data: Path = typer.Option(None, "--data", help=_DATA_HELP),
) -> None:
    """Train on the train split, evaluate on the test split, store both in one JSON file."""
    from sayhi.models import read_greeting_examples
    from sayhi.models.greeting import (
        evaluate_greeting_classifier,
        load_greeting_classifier,
        save_greeting_classifier,
        train_greeting_classifier,
    )

    examples = read_greeting_examples(data)
    model = train_greeting_classifier(examples)
    save_greeting_classifier(model, out)
    # the evaluation stored is that of the model as written (reloaded from disk)
    evaluation = evaluate_greeting_classifier(load_greeting_classifier(out), examples)
    save_greeting_classifier(model, out, evaluation.to_dict())
    _show(evaluation)
    out_console.print(f"wrote {out}")


@greeting_app.command("evaluate")
def evaluate(
    model: Path = typer.Option(None, "--model", help="A model JSON (default: the shipped one)."),
    data: Path = typer.Option(None, "--data", help=_DATA_HELP),
    errors: bool = typer.Option(False, "--errors", help="List the misclassified utterances."),
) -> None:
    """Accuracy and confusion matrix on the test split, beside the keyword baseline."""
    from sayhi.models import read_greeting_examples
    from sayhi.models.greeting import evaluate_greeting_classifier, load_greeting_classifier

    evaluation = evaluate_greeting_classifier(
        load_greeting_classifier(model), read_greeting_examples(data)
    )
    _show(evaluation, errors)


@greeting_app.command("choose")
def choose(
    heard: str = typer.Argument(None, help="The visitor's first words (leave out: robot opens)."),
    at: str = typer.Option(None, "--at", help="Local time HH:MM (default: now)."),
    locale: str = typer.Option("de-DE", "--locale", help="The station's locale."),
) -> None:
    """What the robot would say: mirror the visitor, or greet by time and locale."""
    from sayhi.errors import ConfigError
    from sayhi.models.greeting import choose_greeting

    now = datetime.datetime.now()
    if at is not None:
        try:
            now = datetime.datetime.combine(now.date(), datetime.time.fromisoformat(at))
        except ValueError as exc:
            raise ConfigError(f"--at must be a time HH:MM, got {at!r}") from exc
    greeting = choose_greeting(heard, now, locale)
    typer.echo(f"{greeting.text}\t{greeting.type}\t{greeting.language}")


def _show(evaluation, errors: bool = False) -> None:
    from sayhi.models.greeting import GREETING_TYPES

    e = evaluation
    out_console.print(
        f"test split: {e.n} utterances (95% Wilson intervals in brackets)\n"
        f"  classifier: type accuracy {e.type_accuracy:.1%} {_wilson(e.type_accuracy, e.n)}, "
        f"greeting accuracy {e.greeting_accuracy:.1%}\n"
        f"  keywords:   type accuracy {e.baseline_type_accuracy:.1%} "
        f"{_wilson(e.baseline_type_accuracy, e.n)}, "
        f"greeting accuracy {e.baseline_greeting_accuracy:.1%}\n"
        f"  paired: type right only by the classifier {e.only_classifier_right}, only by "
        f"the keywords {e.only_baseline_right} (exact McNemar p = {_mcnemar(e):.3f})\n"
        f"  language:   {e.language_accuracy:.1%} of {e.language_n} "
        f"({e.language_undecided} undecided, left to the locale)",
        highlight=False,
    )
    for name, matrix in (("classifier", e.confusion), ("keywords", e.baseline_confusion)):
        out_console.print(f"confusion ({name}; rows true, columns predicted):", highlight=False)
        width = max(len(t) for t in GREETING_TYPES)
        out_console.print(
            " " * (width + 1) + " ".join(f"{t[:8]:>8}" for t in GREETING_TYPES), highlight=False
        )
        for label, row in zip(GREETING_TYPES, matrix, strict=True):
            out_console.print(
                f"{label:>{width}} " + " ".join(f"{v:>8}" for v in row), highlight=False
            )
    if errors:
        out_console.print("errors (utterance, true, predicted):")
        for text, truth, predicted in e.errors:
            out_console.print(f"  {text!r}\t{truth}\t{predicted}", highlight=False)


def _wilson(p: float, n: int, z: float = 1.96) -> str:
    """The 95% Wilson score interval of a proportion ``p`` of ``n``."""
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * (p * (1 - p) / n + z * z / (4 * n * n)) ** 0.5 / (1 + z * z / n)
    return f"[{centre - half:.1%}, {centre + half:.1%}]"


def _mcnemar(e) -> float:
    """Two-sided exact McNemar test on the utterances exactly one of the two got right."""
    from scipy.stats import binomtest

    n = e.only_classifier_right + e.only_baseline_right
    return 1.0 if n == 0 else binomtest(e.only_classifier_right, n, 0.5).pvalue
