"""Pipeline commands: simulate, train, evaluate, demo."""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeElapsedColumn

from sayhi._option import option
from sayhi.cli._app import app
from sayhi.cli._options import Parsed, with_options

console = Console(width=None if Console().is_terminal else 130)
#: Progress (what is being done, bars) goes to stderr, so stdout holds only results.
progress_console = Console(stderr=True, width=None if Console(stderr=True).is_terminal else 130)


def _progress_printer():
    t0 = time.perf_counter()

    def say(msg: str) -> None:
        progress_console.print(f"[dim]{time.perf_counter() - t0:7.1f}s[/dim] {msg}")

    return say


def _simulation_defaults():
    from sayhi.simulate import SimulationOptions

    return SimulationOptions()


def _simulate_to(out: Path, n: int, seed: int, separation: float | None, n_test: int,
                 overwrite: bool, variant: str | None = None,
                 user_opens_share: float | None = None) -> Path:  # fmt: skip
    from sayhi.data import DatasetInfo, write_dataset
    from sayhi.simulate import SIMULATED_SCHEMA_ID, SUITE_VERSION, simulate, variant_options
    from sayhi.simulate import variant as get_variant

    v = get_variant(variant or "default")
    opts = variant_options(v, seed, n, n_test, separation=separation,
                           user_opens_share=user_opens_share)  # fmt: skip
    info = DatasetInfo(
        name=f"simulated-{n}-seed{seed}" + (f"-{v.name}" if variant else ""),
        description="Simulated single-user museum interactions (sayhi.simulate); not real data.",
        schema_id=SIMULATED_SCHEMA_ID,
        simulated=True,
        extra={
            "seed": seed,
            "separation": opts.behaviour.separation,
            "n_test": n_test,
            "variant": v.name,
            "suite": SUITE_VERSION,
            "user_opens_share": opts.user_opens_share,
        },  # fmt: skip
    )
    with Progress("[progress.description]{task.description}", BarColumn(), MofNCompleteColumn(),
                  TimeElapsedColumn(), console=progress_console, transient=True) as bar:  # fmt: skip
        task = bar.add_task("simulating interactions", total=n)

        def stream():
            for inter in simulate(opts):
                yield inter
                bar.advance(task)

        return write_dataset(out, stream(), info, overwrite=overwrite)


_SIM = _simulation_defaults()


@app.command()
def simulate(
    out: Path = typer.Option(Path("sayhi-data/simulated"), "--out", "-o", help="Dataset folder."),
    n: int = typer.Option(_SIM.n_interactions, "--n", help="Number of interactions (paper: 201)."),
    n_test: int = typer.Option(_SIM.n_test, help="Test interactions, gender balanced (paper: 22)."),
    seed: int = typer.Option(_SIM.seed, help="Random seed: the same seed gives the same dataset."),
    separation: float = typer.Option(
        None,
        help="Difficulty: how much users who open differ from those who wait (0..1); "
        "overrides the variant's.",
    ),
    variant: str = typer.Option(
        None,
        help="A named simulator variant of the frozen suite (default, no-cue, weak-cue, "
        "late-cue, tablet, separation-0.4, separation-0.6, openers-40, openers-75; "
        "docs/simulator.md).",
    ),
    user_opens_share: float = typer.Option(
        None, help="Share of visitors who open (0..1; default 0.59); overrides the variant's."
    ),
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace an existing folder."),
) -> None:
    """Generate a simulated dataset of museum interactions (the embedded default data).

    Calibrated to the paper's dataset: 201 interactions, 88 female / 113 male,
    the user opening in 59 %, ~26,700 frames at 10 fps. Every figure computed
    on it is a figure on simulated data. ``--variant`` picks a named variant
    of the frozen suite (its knobs; explicit knobs override them).
    """
    from sayhi.errors import DatasetError

    if out.exists() and not overwrite:
        raise DatasetError(f"'{out}' already exists; pass --overwrite or choose another --out")
    path = _simulate_to(out, n, seed, separation, n_test, overwrite, variant, user_opens_share)
    console.print(f"dataset written to [bold]{path}[/bold]")


from sayhi.evaluate import PolicyOptions  # noqa: E402
from sayhi.models import TrainOptions, WindowOptions  # noqa: E402
from sayhi.timing import LIVE_SMOOTHING, ConductOptions, Smoothing  # noqa: E402

_T, _S, _P, _C = TrainOptions(), Smoothing(), PolicyOptions(), ConductOptions()


@dataclass(frozen=True)
class TrainCommandOptions:
    """The options of ``sayhi train`` that belong to neither kind's training options."""

    out: Path = option(Path("sayhi-model"), "Model folder to write.", flag=("--out", "-o"))
    policy: str = option(
        "paper", "paper (BlockRNN + action classifier) or window (sayhi's policy)."
    )
    grid: bool = option(False, "Grid search (paper's grid).", flag="--grid/--no-grid")
    folds: int | None = option(
        None, f"Grouped CV folds: of the grid search (default {_T.search.folds}, the paper's) or "
        f"of the window policy's commit-rule tuning (default {_P.folds}).")  # fmt: skip
    scheduler: str | None = option(None, "Dask scheduler address for the grid search.")
    seed: int = option(_T.seed, "Seed of the training (either kind).")


@app.command()
@with_options(TrainOptions, WindowOptions, TrainCommandOptions)
def train(
    args: Parsed,
    dataset: Path = typer.Argument(
        ..., help="Dataset folder (see `sayhi simulate`, `sayhi extract`)."
    ),
) -> None:
    """Train a timing policy on a dataset's train split.

    ``--policy paper``: the paper's timing model (forecaster + action
    classifier). ``--policy window``: sayhi's window classifier with a commit
    rule tuned on grouped folds of the train split.
    """
    from dataclasses import replace

    from sayhi.data import open_dataset
    from sayhi.errors import ConfigError

    o = args.build(TrainCommandOptions)
    if o.policy not in ("paper", "window"):
        raise ConfigError(f"--policy must be paper or window, got {o.policy!r}")
    ds = open_dataset(dataset)
    if o.policy == "window":
        from sayhi.evaluate import train_policy
        from sayhi.timing import save_window_policy

        window = args.build(WindowOptions, base=_P.window, seed=o.seed)
        opts = replace(_P, folds=o.folds or _P.folds, window=window)
        pol, record = train_policy(_train_split(ds), opts, _progress_printer())
        record |= {"dataset": str(ds.root), "simulated": bool(ds.info.simulated)}
        save_window_policy(pol, o.out, record)
    else:
        _train_paper(ds, o.out, args.build(TrainOptions, base=_T, seed=o.seed), o.grid,
                     o.folds or _T.search.folds, o.scheduler)  # fmt: skip
    console.print(f"model written to [bold]{o.out}[/bold]")


def _train_split(ds) -> list:
    from sayhi.errors import ConfigError

    train = list(ds.interactions("train"))
    if not train:
        raise ConfigError(f"dataset '{ds.root}' has no interactions in split 'train'; assign "
                          "splits with `sayhi dataset split`")  # fmt: skip
    return train


def _train_paper(ds, out, opts: TrainOptions, grid: bool, folds: int, scheduler) -> None:
    from dataclasses import replace

    from sayhi.models import SearchOptions, save_bundle, train_bundle
    from sayhi.models.action import PAPER_GRIDS

    grid_of = PAPER_GRIDS.get(opts.action) if grid else None
    search = SearchOptions(grid=grid_of, folds=folds, n_jobs=-1,
                           backend="dask" if scheduler else "loky")  # fmt: skip
    opts = replace(opts, search=search)
    opts.check()
    client = None
    if scheduler:
        from distributed import Client

        client = Client(scheduler)
    try:
        bundle = train_bundle(ds, opts, _progress_printer())
    finally:
        if client is not None:
            client.close()
    save_bundle(bundle, out)


@app.command()
def evaluate(
    model: Path = typer.Argument(..., help="Model folder from `sayhi train` or `sayhi demo`."),
    dataset: Path = typer.Argument(..., help="Dataset folder."),
    split: str = typer.Option("test", help="Split to evaluate: test, train or all."),
    protocol: str = typer.Option(
        "station",
        help="station: score what `sayhi run` does with the policy (the session opens a few "
        "frames after the visitor is seen; listening is kept once started; the listen "
        "timeout; never greeting a talking visitor or nobody; the live smoothing of the "
        "paper's pipeline). paper: the paper's protocol (every frame from the first, greet "
        "at the first speak, listen while listen, no smoothing): Tables IV-V as published.",
    ),
    min_dwell: int = typer.Option(
        None,
        help="Smoothing of the paper's pipeline: frames a new action must persist (default: "
        f"the protocol's, {LIVE_SMOOTHING.min_dwell} for station as `sayhi run`, 1 for paper). "
        "A window policy's own commit rule decides: ignored there.",
    ),
    hysteresis: float = typer.Option(
        None, help="Smoothing of the paper's pipeline: score margin to switch action."
    ),
    listen_timeout: float = typer.Option(
        _C.listen_timeout_s,
        help="Station protocol: seconds of listening without the visitor speaking before the "
        "robot greets (a policy that does not decide its greeting: `sayhi run --listen-timeout`).",
    ),
    lost_after: float = typer.Option(
        _C.lost_after_s,
        help="Station protocol: seconds with nobody in view that end the session "
        "(`sayhi run --lost-after`).",
    ),
    n_boot: int = typer.Option(1000, help="Bootstrap replicates of the 95 % intervals."),
    out: Path = typer.Option(
        None,
        "--out",
        "-o",
        help="Write results.json here (with per_interaction: what each visitor experienced).",
    ),  # fmt: skip
) -> None:
    """Run a policy (either kind of model folder) over a dataset and score it.

    Prints Tables IV/V, the label 5 frames ahead, and the event metrics with
    95 % bootstrap intervals over interactions beside the Furhat rule (paired).
    By default (``--protocol station``) every figure is of what the robot
    does per frame in ``sayhi run``; ``--protocol paper`` scores the
    policy's decisions as the paper does.
    """
    from sayhi.errors import ConfigError, DatasetError
    from sayhi.evaluate import (
        compare,
        evaluate_actions,
        interaction_events,
        policy_runs,
        standard_rules,
    )
    from sayhi.evaluate import station_runs as run_station

    if split not in ("test", "train", "all"):
        raise ConfigError(f"--split must be test, train or all, got {split!r}")
    pol, station = _policy_as(model, protocol, min_dwell, hysteresis, listen_timeout, lost_after)
    ds = _dataset_for(pol, model, dataset)
    inters = list(ds.interactions(None if split == "all" else split))
    if not inters:
        raise DatasetError(f"dataset '{dataset}' has no interactions in split {split!r}")
    acted, _ = policy_runs(pol, inters) if station is None else run_station(pol, inters, station)
    ev = evaluate_actions(acted, inters)
    per = [interaction_events(i.interaction_id, i.opener, acted[i.interaction_id], i.labels,
                              i.utterance_frame).to_json()
           for i in inters if i.opener != "unknown"]  # fmt: skip
    name = f"{model.name} (as deployed)"
    cmp = compare({ds.info.name or "dataset": inters}, standard_rules({name: pol}, None, station),
                  name, n_boot)  # fmt: skip
    _print_evaluation(ev, cmp, bool(ds.info.simulated), protocol)
    if out:
        _write_results(out, {"protocol": protocol, "now": ev["now"].to_json(),
                             "ahead": ev["ahead"].to_json(), "events": ev["events"].to_json(),
                             "comparison": cmp, "per_interaction": per})  # fmt: skip


def _policy_as(model: Path, protocol: str, min_dwell: int | None, hysteresis: float | None,
               listen_timeout: float, lost_after: float):  # fmt: skip
    """(the policy, the station's conduct or None) that ``--protocol`` scores."""
    from sayhi.errors import ConfigError
    from sayhi.timing import load_policy

    if protocol not in ("station", "paper"):
        raise ConfigError(f"--protocol must be station or paper, got {protocol!r}")
    station = None
    if protocol == "station":
        station = ConductOptions(listen_timeout_s=listen_timeout, lost_after_s=lost_after)
    default = LIVE_SMOOTHING if station else _S
    pol = load_policy(model, Smoothing(default.min_dwell if min_dwell is None else min_dwell,
                                       default.hysteresis if hysteresis is None else hysteresis))  # fmt: skip
    return pol, station


def _write_results(out: Path, results: dict) -> None:
    from sayhi._atomic import atomic_write_bytes

    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(out, json.dumps(results, indent=1).encode())
    console.print(f"results written to [bold]{out}[/bold]")


def _dataset_for(policy, model: Path, dataset: Path):
    """The dataset, opened; refused when it lacks a feature part the model was trained with."""
    from sayhi.data import open_dataset
    from sayhi.timing import check_policy_parts

    ds = open_dataset(dataset)
    check_policy_parts(policy, ds.parts, str(model), f"dataset '{dataset}'")
    return ds


def _print_evaluation(ev: dict, cmp: dict, simulated: bool, protocol: str) -> None:
    from sayhi.evaluate import PAPER_TABLE_IV, PAPER_TABLE_V, comparison_rows
    from sayhi.evaluate.report import confusion_table, metrics_rows
    from sayhi.evaluate.tables import SIMULATED_NOTE, Table

    note = (SIMULATED_NOTE if simulated else "") + (
        " What the robot does in `sayhi run` (--protocol station)." if protocol == "station"
        else " The paper's protocol.")  # fmt: skip
    now = ev["now"].to_json()
    console.print(confusion_table("Timing classifier confusion (ours (paper))", now["confusion_pred_by_true"],
                            PAPER_TABLE_IV, note).rich())  # fmt: skip
    console.print(Table("Timing classifier metrics", ["", "precision", "recall", "F1", "accuracy"],
                        metrics_rows(now, PAPER_TABLE_V), note).rich())  # fmt: skip
    console.print(Table("Against the label 5 frames ahead", ["", "precision", "recall", "F1",
                        "accuracy"], metrics_rows(ev["ahead"].to_json(), None), note).rich())  # fmt: skip
    cols, rows = comparison_rows(cmp)
    console.print(Table("Event and frame metrics, 95 % bootstrap intervals over interactions",
                        cols, rows, note + " Rates in %, times in s.").rich())  # fmt: skip


@app.command()
def demo(
    out: Path = typer.Option(
        Path("sayhi-demo"), "--out", "-o", help="Folder for data, model, report."
    ),
    quick: bool = typer.Option(
        False, "--quick", help="A small run (~1 min) for tests and a first look."
    ),
    paper: bool = typer.Option(
        False, "--paper", help="The paper's full settings (hours on 2 cores)."
    ),
    seed: int = typer.Option(0, help="Seed of the simulated dataset and the models."),
) -> None:
    """Simulate the default dataset, train every model, evaluate as deployed, write a report.

    Prints the paper's Tables I–V with our numbers beside the paper's, the
    forecast baselines, baselines without learning, event metrics and a
    smoothing sweep. All our figures come from SIMULATED data.
    """
    from sayhi.data import open_dataset
    from sayhi.errors import ConfigError
    from sayhi.evaluate import PRESETS, compare_policies, run_experiment
    from sayhi.evaluate.report import experiment_tables, headline, write_report
    from sayhi.models import save_bundle
    from sayhi.timing import save_window_policy

    if quick and paper:
        raise ConfigError("--quick and --paper exclude each other")
    preset = PRESETS["quick" if quick else "paper" if paper else "demo"]
    t0 = time.perf_counter()
    say = _progress_printer()
    data_dir = out / f"dataset-{preset.n_interactions}-seed{seed}"
    if not (data_dir / "manifest.csv").exists():
        say(f"simulating {preset.n_interactions} interactions into {data_dir}")
        _simulate_to(data_dir, preset.n_interactions, seed, None, preset.n_test, overwrite=True)
    ds = open_dataset(data_dir)
    result = run_experiment(ds, preset, say, seed=seed)
    compare_policies(result, ds, preset, say, seed=seed)
    result.figures["seconds"]["demo_total"] = round(time.perf_counter() - t0, 1)
    for table in experiment_tables(result.figures):
        console.print(table.rich())
    report = write_report(result, out / "report")
    model = save_bundle(result.bundle, out / "model")
    ours = save_window_policy(result.policy, out / "policy", result.policy_training)
    console.print(f"\nreport: [bold]{report / 'report.md'}[/bold]\nfigures: {report / 'figures'}"
                  f"\nall figures as JSON: {report / 'results.json'}\nmodel (paper's pipeline): {model}"
                  f"\nmodel (sayhi policy): {ours}"
                  f"\ndataset: {data_dir}\n(total {time.perf_counter() - t0:.0f} s; "
                  "all figures from simulated data)")  # fmt: skip
    console.print("\n".join(headline(result.figures)), markup=False, soft_wrap=True)
