"""``sayhi benchmark``: policies side by side over several held-out simulated datasets."""

from __future__ import annotations

import json
import time
from dataclasses import replace
from pathlib import Path

import typer

from sayhi.cli._app import app
from sayhi.cli._pipeline import _P, console


@app.command()
def benchmark(
    models: list[Path] = typer.Argument(
        None,
        help="Model folders (either kind); the first is the reference of the paired differences.",
    ),
    seeds: list[int] = typer.Option(
        [1, 2, 3],
        "--seed",
        help="Seeds of the held-out datasets (repeat the option; default: the development "
        "seeds 1-3; --suite uses each variant's own TEST seeds instead).",
    ),
    n: int = typer.Option(60, help="Interactions per held-out dataset."),
    train: Path = typer.Option(None, help="Dataset whose train split fits the shortcut "
                               "baselines (distance only; distance + time since close)."),  # fmt: skip
    dataset: Path = typer.Option(
        None,
        help="Instead: grouped k-fold over this dataset (your "
        "own recordings): sayhi's policy and the baselines refitted "
        "per fold.",
    ),
    folds: int = typer.Option(5, help="Folds of --dataset."),
    max_iter: int = typer.Option(
        _P.window.max_iter, help="--dataset: boosting iterations of sayhi's policy."
    ),
    n_boot: int = typer.Option(1000, help="Bootstrap replicates of the 95 % intervals."),
    out: Path = typer.Option(None, "--out", "-o", help="Write the comparison as JSON here."),
    variant: str = typer.Option(
        None,
        help="Simulate the held-out datasets with this variant of the frozen suite "
        "(`sayhi simulate --help`); --separation / --user-opens-share override its knobs.",
    ),
    separation: float = typer.Option(None, help="Simulator difficulty (0..1) of the datasets."),
    user_opens_share: float = typer.Option(None, help="Share of visitors who open (0..1)."),
    suite: str = typer.Option(
        None,
        help="Run every policy kind on every variant of this frozen suite (v1) on the "
        "variants' TEST seeds: the model folders given (or, without any, every kind trained "
        "on the default variant's training set) on each variant, every kind with the same "
        "commit-rule tuning, and a trade-off curve each. Progress on stderr.",
    ),
    train_each: bool = typer.Option(
        False,
        "--train-each",
        help="--suite: also train every kind on each variant's own training set (in-domain; "
        "beside the default-trained models run on it: shift); the time it takes: "
        "docs/policy.md.",
    ),
    quick: bool = typer.Option(False, "--quick", help="--suite: tiny (few interactions, 1 test "
                               "seed, small training)."),  # fmt: skip
    only: list[str] = typer.Option(None, "--only", help="--suite: only these variants (repeat)."),
    kinds: list[str] = typer.Option(None, "--kinds", help="--suite: only these policy kinds "
                                    "(repeat; default all: 'paper pipeline', 'sayhi policy', "
                                    "'hazard policy', 'shortcut: mouth cue', 'shortcut: "
                                    "distance', 'shortcut: distance + time')."),  # fmt: skip
    scheduler: str = typer.Option(None, help="--suite: Dask scheduler address; the variants run "
                                  "on its workers."),  # fmt: skip
    figure: Path = typer.Option(None, help="--suite: write the trade-off curves here (PNG; "
                                "default: beside --out; the reliability plot beside it)."),  # fmt: skip
) -> None:
    """Policies side by side with 95 % intervals: over held-out simulated datasets, k-fold,
    or every policy kind on every variant of a frozen simulator suite (``--suite v1``).

    With model folders: every figure is the mean over freshly simulated
    datasets (``--seed`` x ``--n``) of the figure on each, with a bootstrap
    interval over interactions (resampled within each dataset); the others
    are compared with the first on the same interactions (SIMULATED data).
    With ``--dataset``: grouped k-fold over that dataset instead (the paper's
    pipeline is not refitted per fold: its BlockRNN takes minutes a fit).
    """
    from sayhi.errors import ConfigError
    from sayhi.evaluate import comparison_rows
    from sayhi.evaluate.tables import Table

    models = models or []
    if suite is not None:
        return _suite(models, suite, train_each, quick, only, kinds, scheduler, n_boot, out, figure)
    if train_each or quick or only or kinds or scheduler or figure:
        raise ConfigError("--train-each, --quick, --only, --kinds, --scheduler and --figure need "
                          "--suite")  # fmt: skip
    if dataset is not None:
        if models:
            raise ConfigError("give either model folders or --dataset (k-fold), not both")
        result, title, note = _kfold(dataset, folds, max_iter, n_boot)
    else:
        knobs = {"separation": separation, "user_opens_share": user_opens_share}
        result, title, note = _held_out(models, seeds, n, train, variant, knobs, n_boot)
    cols, rows = comparison_rows(result)
    console.print(Table(title, cols, rows, note + " Value [95 % bootstrap interval]; rates in %, "
                        "times in s; mean over datasets / folds.").rich())  # fmt: skip
    _write_json(result, out)


def _kfold(dataset: Path, folds: int, max_iter: int, n_boot: int) -> tuple[dict, str, str]:
    from sayhi.data import open_dataset
    from sayhi.errors import ConfigError
    from sayhi.evaluate import kfold_comparison
    from sayhi.evaluate.tables import SIMULATED_NOTE

    if folds < 2:
        raise ConfigError(f"--folds must be at least 2, got {folds}")
    ds = open_dataset(dataset)
    inters = list(ds.interactions(None))
    if len(inters) < folds:
        raise ConfigError(f"dataset '{dataset}' has {len(inters)} interactions for {folds} folds")
    opts = replace(_P, window=replace(_P.window, max_iter=max_iter))
    result = kfold_comparison(inters, folds, opts, n_boot=n_boot, progress=console.print)
    title = f"Grouped {folds}-fold over {dataset} ({len(inters)} interactions)"
    return result, title, SIMULATED_NOTE if ds.info.simulated else ""


def _held_out(models: list[Path], seeds, n: int, train: Path | None, variant: str | None,
              knobs: dict, n_boot: int) -> tuple[dict, str, str]:  # fmt: skip
    from sayhi.data import open_dataset
    from sayhi.errors import ConfigError
    from sayhi.evaluate import compare, standard_rules
    from sayhi.evaluate.tables import SIMULATED_NOTE
    from sayhi.simulate import simulate, variant_options
    from sayhi.simulate import variant as get_variant
    from sayhi.timing import load_policy

    if not models:
        raise ConfigError("give model folders to compare, or --dataset for k-fold")
    if n < 2:
        raise ConfigError(f"--n must be at least 2 interactions, got {n}")
    if len(set(m.name for m in models)) != len(models):
        raise ConfigError("model folders must have different names (they label the rows)")
    v = get_variant(variant or "default")
    policies = {m.name: load_policy(m) for m in models}
    train_inters = list(open_dataset(train).interactions("train")) if train else None
    held = {f"seed {s}": list(simulate(variant_options(v, s, n, **knobs))) for s in seeds}
    result = compare(held, standard_rules(policies, train_inters), models[0].name, n_boot)
    result["variant"] = v.name
    title = f"Held-out simulated datasets ({v.name} variant): {len(seeds)} seeds x {n} interactions"
    return result, title, SIMULATED_NOTE


def _write_json(result: dict, out: Path | None) -> None:
    if out:
        from sayhi._atomic import atomic_write_bytes

        out.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_bytes(out, json.dumps(result, indent=1).encode())
        console.print(f"results written to [bold]{out}[/bold]")


def _folder_policies(models: list[Path]) -> dict:
    """Model folders as scored policies: a window policy with its own commit rule; the
    paper's pipeline with the default rule (its folder holds none; the curves sweep it)."""
    from sayhi.evaluate import PaperScores, ScoredPolicy
    from sayhi.timing import CommitRule, WindowPolicy, load_policy

    out = {}
    for m in models:
        pol = load_policy(m)
        if isinstance(pol, WindowPolicy):
            out[m.name] = ScoredPolicy(pol.classifier, pol.rule, {"folder": m.name})
        else:
            out[m.name] = ScoredPolicy(PaperScores(pol), CommitRule(), {
                "folder": m.name, "commit_rule": "the default (not tuned: the folder has none)"})  # fmt: skip
    return out


def _suite(models, suite, train_each, quick, only, kinds, scheduler, n_boot, out, figure) -> None:
    import sys
    from dataclasses import replace

    from rich.console import Console

    from sayhi.errors import ConfigError
    from sayhi.evaluate import KINDS, QUICK_SUITE, SuiteOptions, check_kinds, run_suite, suite_rows
    from sayhi.evaluate.tables import SIMULATED_NOTE, Table
    from sayhi.simulate import SOURCES, SUITES, variant

    if suite not in SUITES:
        raise ConfigError(f"--suite: unknown suite {suite!r}; known: {', '.join(SUITES)}")
    for name in only or []:
        variant(name, suite)
    opts = replace(QUICK_SUITE if quick else SuiteOptions(), suite=suite, train_each=train_each,
                   variants=tuple(only) if only else None, kinds=check_kinds(kinds or KINDS),
                   n_boot=QUICK_SUITE.n_boot if quick else n_boot)  # fmt: skip
    given = _folder_policies(models) if models else None
    err, t0 = Console(stderr=True), time.perf_counter()
    result = run_suite(opts, lambda m: err.print(f"{time.perf_counter() - t0:7.1f}s {m}"),
                       scheduler, given)  # fmt: skip
    cols, rows = suite_rows(result)
    console.print(Table(f"Suite {suite}{' (quick)' if quick else ''}: TEST seeds of every variant",
                        cols, rows, SIMULATED_NOTE + " Value [95 % bootstrap interval]; rates in "
                        "%, times in s; every policy with the same commit-rule tuning on its "
                        "training set.").rich())  # fmt: skip
    console.print(Table("Where the simulator's behaviours come from", ["behaviour", "source",
                        "figures it drives (assumptions)"],
                        [[s.behaviour, f"{s.kind}: {s.detail}", s.drives] for s in SOURCES]
                        ).rich())  # fmt: skip
    _calibration_table(result)
    _write_json(result, out)
    _suite_figures(result, figure or (out.with_suffix(".png") if out else None))
    sys.stderr.flush()


def _calibration_table(result: dict) -> None:
    from sayhi.evaluate import calibration_rows
    from sayhi.evaluate.tables import SIMULATED_NOTE, Table

    cols, rows = calibration_rows(result)
    if rows:
        console.print(Table("Calibration of P(visitor opens) on the TEST frames at risk", cols,
                            rows, SIMULATED_NOTE + " Brier [95 % bootstrap interval over "
                            "interactions]; the constant's: at the frames' own opener share; "
                            "skill = 1 - Brier / constant's.").rich())  # fmt: skip


def _suite_figures(result: dict, figure: Path | None) -> None:
    """The trade-off curves at ``figure`` and, where a kind gives a probability that the
    visitor will open, its reliability plot beside them (``<name>-reliability.png``)."""
    from sayhi.evaluate import suite_curves_plot, suite_reliability_plot

    if not figure:
        return
    figure.parent.mkdir(parents=True, exist_ok=True)
    suite_curves_plot(result, figure)
    console.print(f"trade-off curves written to [bold]{figure}[/bold]")
    if any((rec.get("in_domain") or rec["shift"]).get("calibration")
           for rec in result["variants"].values()):  # fmt: skip
        reliability = figure.with_name(f"{figure.stem}-reliability.png")
        suite_reliability_plot(result, reliability)
        console.print(f"reliability written to [bold]{reliability}[/bold]")
