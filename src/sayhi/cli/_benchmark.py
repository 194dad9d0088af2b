"""``sayhi benchmark``: policies side by side over several held-out simulated datasets."""

from __future__ import annotations

import json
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
        [1, 2, 3], "--seed", help="Seeds of the held-out datasets (repeat the option)."
    ),
    n: int = typer.Option(60, help="Interactions per held-out dataset."),
    train: Path = typer.Option(
        None,
        help="Dataset whose train split fits the shortcut "
        "baselines (distance only; distance + time since close).",
    ),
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
) -> None:
    """Policies side by side with 95 % intervals: over held-out simulated datasets, or k-fold.

    With model folders: every figure is the mean over freshly simulated
    datasets (``--seed`` x ``--n``) of the figure on each, with a bootstrap
    interval over interactions (resampled within each dataset); the others
    are compared with the first on the same interactions (SIMULATED data).
    With ``--dataset``: grouped k-fold over that dataset instead (the paper's
    pipeline is not refitted per fold: its BlockRNN takes minutes a fit).
    """
    from sayhi.data import open_dataset
    from sayhi.errors import ConfigError
    from sayhi.evaluate import compare, comparison_rows, kfold_comparison, standard_rules
    from sayhi.evaluate.tables import SIMULATED_NOTE, Table
    from sayhi.simulate import SimulationOptions, simulate
    from sayhi.timing import load_policy

    models = models or []
    if dataset is not None:
        if models:
            raise ConfigError("give either model folders or --dataset (k-fold), not both")
        if folds < 2:
            raise ConfigError(f"--folds must be at least 2, got {folds}")
        ds = open_dataset(dataset)
        inters = list(ds.interactions(None))
        if len(inters) < folds:
            raise ConfigError(
                f"dataset '{dataset}' has {len(inters)} interactions for {folds} folds"
            )
        opts = replace(_P, window=replace(_P.window, max_iter=max_iter))
        result = kfold_comparison(inters, folds, opts, n_boot=n_boot, progress=console.print)
        title = f"Grouped {folds}-fold over {dataset} ({len(inters)} interactions)"
        note = SIMULATED_NOTE if ds.info.simulated else ""
    else:
        if not models:
            raise ConfigError("give model folders to compare, or --dataset for k-fold")
        if n < 2:
            raise ConfigError(f"--n must be at least 2 interactions, got {n}")
        if len(set(m.name for m in models)) != len(models):
            raise ConfigError("model folders must have different names (they label the rows)")
        policies = {m.name: load_policy(m) for m in models}
        train_inters = list(open_dataset(train).interactions("train")) if train else None
        held = {f"seed {s}": list(simulate(SimulationOptions(n_interactions=n, n_test=1, seed=s)))
                for s in seeds}  # fmt: skip
        result = compare(held, standard_rules(policies, train_inters), models[0].name, n_boot)
        title = f"Held-out simulated datasets: {len(seeds)} seeds x {n} interactions"
        note = SIMULATED_NOTE
    cols, rows = comparison_rows(result)
    console.print(Table(title, cols, rows, note + " Value [95 % bootstrap interval]; rates in %, "
                        "times in s; mean over datasets / folds.").rich())  # fmt: skip
    if out:
        from sayhi._atomic import atomic_write_bytes

        out.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_bytes(out, json.dumps(result, indent=1).encode())
        console.print(f"results written to [bold]{out}[/bold]")
