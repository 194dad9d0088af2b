"""``sayhi benchmark``: policies side by side over several held-out simulated datasets."""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, replace
from pathlib import Path

import typer

from sayhi._option import option
from sayhi.cli._app import app
from sayhi.cli._options import Parsed, with_options
from sayhi.cli._pipeline import _P, console
from sayhi.evaluate import KINDS, SuiteOptions
from sayhi.models import WindowOptions


@dataclass(frozen=True)
class BenchmarkOptions:
    """The options of ``sayhi benchmark`` that are not the suite's or the window policy's."""

    seeds: tuple[int, ...] = option(
        (1, 2, 3), "Seeds of the held-out datasets (repeat the option; default: the development "
        "seeds 1-3; --suite uses each variant's own TEST seeds instead).", flag="--seed",
        many=True)  # fmt: skip
    n: int = option(60, "Interactions per held-out dataset.")
    train: Path | None = option(
        None, "Dataset whose train split fits the shortcut baselines (distance only; distance + "
        "time since close).")  # fmt: skip
    dataset: Path | None = option(
        None, "Instead: grouped k-fold over this dataset (your own recordings): sayhi's policy "
        "and the baselines refitted per fold.")  # fmt: skip
    folds: int = option(5, "Folds of --dataset.")
    out: Path | None = option(None, "Write the comparison as JSON here.", flag=("--out", "-o"))
    variant: str | None = option(
        None,
        "Simulate the held-out datasets with this variant of the frozen suite "
        "(`sayhi simulate --help`); --separation / --user-opens-share override its knobs.",
    )
    separation: float | None = option(None, "Simulator difficulty (0..1) of the datasets.")
    user_opens_share: float | None = option(None, "Share of visitors who open (0..1).")
    suite: str | None = option(
        None, "Run every policy kind on every variant of this frozen suite (v1) on the "
        "variants' TEST seeds: the model folders given (or, without any, every kind trained "
        "on the default variant's training set) on each variant, every kind with the same "
        "commit-rule tuning, and a trade-off curve each. Progress on stderr.")  # fmt: skip
    scheduler: str | None = option(
        None, "--suite: Dask scheduler address; the variants run on its workers."
    )
    figure: Path | None = option(
        None, "--suite: write the trade-off curves here (PNG; default: beside --out; the "
        "reliability plot beside it)."
    )


@app.command()
@with_options(BenchmarkOptions, WindowOptions, SuiteOptions)
def benchmark(
    args: Parsed,
    models: list[Path] = typer.Argument(
        None,
        help="Model folders (either kind); the first is the reference of the paired differences.",
    ),
) -> None:
    """Policies side by side with 95 % intervals: over held-out simulated datasets, k-fold,
    or every policy kind on every variant of a frozen simulator suite (``--suite v1``).

    With model folders: every figure is the mean over freshly simulated
    datasets (``--seed`` x ``--n``) of the figure on each, with a bootstrap
    interval over interactions (resampled within each dataset); the others
    are compared with the first on the same interactions (SIMULATED data).
    With ``--dataset``: grouped k-fold over that dataset instead (the paper's
    pipeline is not refitted per fold: its BlockRNN takes minutes a fit).
    ``--max-iter`` is for ``--dataset``.
    """
    from sayhi.errors import ConfigError
    from sayhi.evaluate import comparison_rows
    from sayhi.evaluate.tables import Table

    models, o = models or [], args.build(BenchmarkOptions)
    suite = args.build(SuiteOptions)
    if o.suite is not None:
        return _suite(models, o, suite)
    if (suite.train_each or suite.quick or suite.variants or tuple(suite.kinds) != KINDS
            or o.scheduler or o.figure):  # fmt: skip
        raise ConfigError("--train-each, --quick, --only, --kinds, --scheduler and --figure need "
                          "--suite")  # fmt: skip
    if o.dataset is not None:
        if models:
            raise ConfigError("give either model folders or --dataset (k-fold), not both")
        window = args.build(WindowOptions, base=_P.window)
        result, title, note = _kfold(o.dataset, o.folds, window, suite.n_boot)
    else:
        knobs = {"separation": o.separation, "user_opens_share": o.user_opens_share}
        result, title, note = _held_out(models, o.seeds, o.n, o.train, o.variant, knobs,
                                        suite.n_boot)  # fmt: skip
    cols, rows = comparison_rows(result)
    console.print(Table(title, cols, rows, note + " Value [95 % bootstrap interval]; rates in %, "
                        "times in s; mean over datasets / folds.").rich())  # fmt: skip
    _write_json(result, o.out)


def _kfold(dataset: Path, folds: int, window, n_boot: int) -> tuple[dict, str, str]:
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
    opts = replace(_P, window=window)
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


def _suite(models: list[Path], o: BenchmarkOptions, given: SuiteOptions) -> None:
    import sys

    from rich.console import Console

    from sayhi.errors import ConfigError
    from sayhi.evaluate import QUICK_SUITE, check_kinds, run_suite, suite_rows
    from sayhi.evaluate.tables import SIMULATED_NOTE, Table
    from sayhi.simulate import SOURCES, SUITES, variant

    suite, quick = o.suite, given.quick
    if suite not in SUITES:
        raise ConfigError(f"--suite: unknown suite {suite!r}; known: {', '.join(SUITES)}")
    for name in given.variants or []:
        variant(name, suite)
    opts = replace(QUICK_SUITE if quick else SuiteOptions(), suite=suite,
                   train_each=given.train_each, variants=given.variants,
                   kinds=check_kinds(given.kinds or KINDS), n_boot=QUICK_SUITE.n_boot if quick else given.n_boot)  # fmt: skip
    folders = _folder_policies(models) if models else None
    err, t0 = Console(stderr=True), time.perf_counter()
    result = run_suite(opts, lambda m: err.print(f"{time.perf_counter() - t0:7.1f}s {m}"),
                       o.scheduler, folders)  # fmt: skip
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
    _write_json(result, o.out)
    _suite_figures(result, o.figure or (o.out.with_suffix(".png") if o.out else None))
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
