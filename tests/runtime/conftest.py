"""Fixtures of the runtime tests: a small simulated dataset and a tiny trained model (once)."""

from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path

import pytest
from runtime_helpers import train_tiny_model, visitor_script

from sayhi.data import DatasetInfo, open_dataset, write_dataset
from sayhi.simulate import SimulationOptions, simulate
from sayhi.timing import CommitRule


@pytest.fixture(scope="session")
def sim_dataset(tmp_path_factory):
    """10 simulated interactions (seed 3), 4 of them test."""
    root = tmp_path_factory.mktemp("runtime") / "sim"
    options = SimulationOptions(n_interactions=10, n_test=4, seed=3)
    write_dataset(root, simulate(options), DatasetInfo(name="sim", simulated=True))
    return root


@pytest.fixture(scope="session")
def tiny_model(sim_dataset, tmp_path_factory):
    """ZeroVelocityForecaster + a 10-tree random forest trained on the train split."""
    return train_tiny_model(sim_dataset, tmp_path_factory.mktemp("runtime") / "model")


@pytest.fixture(scope="session")
def window_policy(sim_dataset, tmp_path_factory) -> Path:
    """A small window policy (8 boosting rounds) trained on the train split, a 3 s deadline."""
    from sayhi.models import WindowOptions, fit_window_classifier
    from sayhi.timing import WindowPolicy, save_window_policy

    train = list(open_dataset(sim_dataset).interactions("train"))
    small = WindowOptions(n_components=6, max_iter=8, frame_step=4, pca_frames=500)
    rule = CommitRule(min_close_s=0.5, evidence_frames=5, threshold=0.7, max_wait_s=3.0)
    folder = tmp_path_factory.mktemp("window") / "policy"
    return save_window_policy(WindowPolicy(fit_window_classifier(train, small), rule), folder)


@dataclass
class Replayed:
    log: Path
    spans: list
    summary: object
    printed: str


@pytest.fixture(scope="session")
def replayed(sim_dataset, tiny_model, tmp_path_factory) -> Replayed:
    """All 10 simulated interactions through the loop once (console robot, consent always).

    Read-only for the tests that use it (they copy the log before changing anything).
    """
    from sayhi.runtime import StationOptions, constant_greeter
    from sayhi.runtime._launch import LaunchOptions, build_loop
    from sayhi.runtime.sources import ReplaySource

    tmp = tmp_path_factory.mktemp("replayed")
    src = ReplaySource(sim_dataset)
    for _ in iter(src.read, None):
        pass
    script = visitor_script(src.spans, tmp / "visitor.txt")
    o = LaunchOptions(model=tiny_model, replay=sim_dataset, robot=f"console:{script}",
                      log=tmp / "log", station=StationOptions(consent="always"))  # fmt: skip
    out = io.StringIO()
    loop = build_loop(o, constant_greeter("Hallo!"), notice=lambda _: None,
                      robot_options={"out": out})  # fmt: skip
    summary = loop.run()
    return Replayed(tmp / "log", src.spans, summary, out.getvalue())
