"""``sayhi benchmark``: policies side by side over several held-out simulated datasets."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from sayhi.cli._app import app
from sayhi.cli._pipeline import console


@app.command()
def benchmark(
    models: list[Path] = typer.Argument(..., help="Model folders (either kind); the first is "
                                        "the reference of the paired differences."),
    seeds: list[int] = typer.Option([1, 2, 3], "--seed", help="Seeds of the held-out datasets "
                                    "(repeat the option)."),
    n: int = typer.Option(60, help="Interactions per held-out dataset."),
    train: Path = typer.Option(None, help="Dataset whose train split fits the shortcut "
                               "baselines (distance only; distance + time since close)."),
    n_boot: int = typer.Option(1000, help="Bootstrap replicates of the 95 % intervals."),
    out: Path = typer.Option(None, "--out", "-o", help="Write the comparison as JSON here."),
) -> None:
    """Evaluate policies on freshly simulated held-out datasets: mean and 95 % interval.

    Every figure is the mean over the datasets of the figure on each, with a
    bootstrap interval over interactions (resampled within each dataset);
    the other policies are compared with the first on the same interactions.
    All figures come from SIMULATED data.
    """
    from sayhi.data import open_dataset
    from sayhi.errors import ConfigError
    from sayhi.evaluate import compare, comparison_rows, standard_rules
    from sayhi.evaluate.tables import SIMULATED_NOTE, Table
    from sayhi.simulate import SimulationOptions, simulate
    from sayhi.timing import load_policy

    if n < 2:
        raise ConfigError(f"--n must be at least 2 interactions, got {n}")
    if len(set(m.name for m in models)) != len(models):
        raise ConfigError("model folders must have different names (they label the rows)")
    policies = {m.name: load_policy(m) for m in models}
    train_inters = list(open_dataset(train).interactions("train")) if train else None
    held = {f"seed {s}": list(simulate(SimulationOptions(n_interactions=n, n_test=1, seed=s)))
            for s in seeds}  # fmt: skip
    result = compare(held, standard_rules(policies, train_inters), models[0].name, n_boot)
    cols, rows = comparison_rows(result)
    console.print(Table(f"Held-out simulated datasets: {len(seeds)} seeds x {n} interactions",
                        cols, rows, SIMULATED_NOTE + " Value [95 % bootstrap interval]; rates "
                        "in %, times in s.").rich())  # fmt: skip
    if out:
        from sayhi._atomic import atomic_write_bytes

        out.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_bytes(out, json.dumps(result, indent=1).encode())
        console.print(f"results written to [bold]{out}[/bold]")
