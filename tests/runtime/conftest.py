"""Fixtures of the runtime tests: a small simulated dataset and a tiny trained model (once)."""

from __future__ import annotations

import pytest
from runtime_helpers import train_tiny_model

from sayhi.data import DatasetInfo, write_dataset
from sayhi.simulate import SimulationOptions, simulate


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
