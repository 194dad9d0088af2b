"""Dataset commands: ``sayhi dataset stats``, ``check``, ``split``, ``to-rosbag``."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.console import Console

from sayhi.cli._app import dataset_app

console = Console(width=None if Console().is_terminal else 130)


@dataset_app.command("check")
def check(dataset: Path = typer.Argument(..., help="Dataset folder.")) -> None:
    """Validate a dataset folder and list every problem found."""
    from sayhi.data import open_dataset

    ds = open_dataset(dataset)
    console.print(f"'{dataset}': valid, {len(ds)} interactions, schema {ds.info.schema_id}")


@dataset_app.command("stats")
def stats(dataset: Path = typer.Argument(..., help="Dataset folder.")) -> None:
    """Print the paper's Table I (frames per class and split) for a dataset."""
    from sayhi.data import class_distribution, open_dataset
    from sayhi.evaluate.tables import render_table_i

    ds = open_dataset(dataset)
    labels = {s: [i.labels for i in ds.interactions(s)] for s in ("train", "test")}
    dist = class_distribution(labels)
    console.print(render_table_i(dist, simulated=ds.info.simulated, name=str(dataset)))


@dataset_app.command("split")
def split(
    dataset: Path = typer.Argument(..., help="Dataset folder."),
    n_test: int = typer.Option(22, help="Number of test interactions (paper: 22)."),
    balance_gender: bool = typer.Option(
        True,
        "--balance-gender/--no-balance-gender",
        help="Half female, half male test interactions, as in the paper.",
    ),
    seed: int = typer.Option(0, help="Random seed of the draw."),
) -> None:
    """Assign train/test splits by interaction (never by frame), in place."""
    from sayhi.data import DatasetWriter, assign_splits, open_dataset

    ds = open_dataset(dataset, require_labels=False)
    splits = assign_splits(ds.manifest, n_test, balance_gender=balance_gender, seed=seed)
    DatasetWriter(dataset, ds.info).set_splits(splits)
    n = sum(v == "test" for v in splits.values())
    console.print(f"'{dataset}': {len(splits) - n} train, {n} test interactions")


@dataset_app.command("to-rosbag")
def to_rosbag(
    logdir: Path = typer.Argument(..., help="The log folder of sayhi run."),
    out: Path = typer.Option(..., "--out", "-o", help="The ROS 2 bag folder to write (new)."),
    storage: str = typer.Option("sqlite3", help="Bag storage: sqlite3 or mcap."),
) -> None:
    """Write the recorded sessions' decisions, scores, greetings and utterances as a ROS 2 bag.

    Topics: /sayhi/decision (sayhi_msgs/Decision, every frame with its scores),
    /sayhi/commit, /sayhi/greeting, /sayhi/utterance and /sayhi/events
    (std_msgs/String, the other records as JSON), stamped with each record's
    wall-clock time; `ros2 bag play` and `rosbags` read it (docs/ros.md).
    """
    from sayhi.runtime import sessions_to_rosbag

    counts = sessions_to_rosbag(logdir, out, storage=storage)
    listing = ", ".join(f"{topic} {n}" for topic, n in sorted(counts.items()))
    console.print(f"wrote '{out}': {sum(counts.values())} messages ({listing})", highlight=False)
