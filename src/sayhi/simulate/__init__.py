"""A simulator of single-user museum interactions: the embedded default data.

The paper's data is not public; the paper itself proposes user simulation as
future work. :func:`simulate` draws interactions in the feature schema with
the paper's dataset shape: 201 interactions, 88 female / 113 male, the user
opening in 59 %, about 26,700 frames at 10 fps, about 48 % wait / 25 % listen /
27 % speak. Everything is pure and deterministic for a seed.

Figures computed on this data are figures on **simulated** data: sayhi says so
wherever it shows one.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from sayhi.errors import ConfigError
from sayhi.simulate._body import face_templates
from sayhi.simulate._render import RENDERED_PARTS, SIMULATED_SCHEMA_ID, Camera, render
from sayhi.simulate._scenario import Behaviour, Scenario, draw_visitor, play
from sayhi.simulate._sources import SOURCES, sources_json
from sayhi.simulate._variants import (
    SUITE_VERSION,
    SUITES,
    Variant,
    suite_fingerprint,
    variant,
    variant_options,
)

if TYPE_CHECKING:  # sayhi.data loads pandas; `sayhi --help` reads SimulationOptions
    from sayhi.data import Interaction

__all__ = ["RENDERED_PARTS", "SIMULATED_SCHEMA_ID", "Behaviour", "Camera", "SimulationOptions",
           "simulate", "simulate_one", "Scenario", "SOURCES", "SUITES", "SUITE_VERSION", "Variant", "sources_json", "suite_fingerprint",
           "variant", "variant_options"]  # fmt: skip


@dataclass(frozen=True)
class SimulationOptions:
    """What to simulate.

    Parameters
    ----------
    n_interactions : int
        Number of interactions (paper: 201).
    female_share : float
        Share of female visitors (paper: 88 / 201).
    user_opens_share : float
        Share of interactions the user opens (paper: 0.59).
    n_test : int
        Size of the gender-balanced test split (paper: 22 = 11 + 11).
    seed : int
    behaviour, camera
        Behaviour of visitors (difficulty) and the robot's camera.
    """

    n_interactions: int = 201
    female_share: float = 88 / 201
    user_opens_share: float = 0.59
    n_test: int = 22
    seed: int = 0
    behaviour: Behaviour = field(default_factory=Behaviour)
    camera: Camera = field(default_factory=Camera)

    def check(self) -> None:
        if self.n_interactions < 2:
            raise ConfigError(f"n_interactions must be at least 2, got {self.n_interactions}")
        if not 1 <= self.n_test < self.n_interactions:
            raise ConfigError(
                f"n_test must be between 1 and {self.n_interactions - 1}, got {self.n_test}"
            )
        for name in ("female_share", "user_opens_share"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ConfigError(f"{name} must be in [0, 1], got {getattr(self, name)}")
        if not 0.0 <= self.behaviour.separation <= 1.0:
            raise ConfigError(f"separation must be in [0, 1], got {self.behaviour.separation}")
        if not all(0.0 <= r < 1.0 for r in self.behaviour.read_share):
            raise ConfigError(f"read_share must be three shares in [0, 1), got "
                              f"{self.behaviour.read_share}")  # fmt: skip


def _exact(n: int, share: float, rng: np.random.Generator, yes, no) -> list:
    k = int(round(n * share))
    values = [yes] * k + [no] * (n - k)
    rng.shuffle(values)
    return values


def simulate_one(seed, gender: str, opener: str, options: SimulationOptions):
    """Simulate one interaction; returns ``(features, detected, Scenario)``."""
    rng = np.random.default_rng(seed)
    visitor = draw_visitor(rng, gender, opener, options.behaviour, n_faces=len(face_templates()[0]))
    scenario = play(rng, visitor, options.behaviour)
    features, detected = render(rng, scenario, options.camera)
    return features, detected, scenario


def simulate(options: SimulationOptions = SimulationOptions()) -> Iterator[Interaction]:
    """Simulate a dataset's interactions, with their split assigned.

    Yields :class:`~sayhi.data.Interaction` objects in id order; the split
    is gender-balanced as the paper's (``n_test`` / 2 female and male).
    """
    from sayhi.data import Interaction, assign_splits

    options.check()
    root = np.random.SeedSequence(options.seed)
    rng = np.random.default_rng(root.spawn(1)[0])
    n = options.n_interactions
    genders = _exact(n, options.female_share, rng, "female", "male")
    openers = _exact(n, options.user_opens_share, rng, "user", "robot")
    ids = [f"sim-{i:04d}" for i in range(n)]
    import pandas as pd

    manifest = pd.DataFrame({"interaction_id": ids, "gender": genders, "opener": openers})
    balance = min(genders.count("female"), genders.count("male")) >= options.n_test // 2 + 1
    splits = assign_splits(manifest, options.n_test, balance_gender=balance, seed=options.seed)
    for i, seed in enumerate(root.spawn(n + 1)[1:]):
        features, detected, sc = simulate_one(seed, genders[i], openers[i], options)
        yield Interaction(
            interaction_id=ids[i],
            features=features,
            labels=sc.labels,
            timestamps=np.arange(len(features)) / 10.0,
            meta={
                "split": splits[ids[i]],
                "gender": genders[i],
                "opener": openers[i],
                "source": f"simulated(seed={options.seed})",
                "utterance_s": sc.utterance_s,
            },
            detected=detected,
        )
