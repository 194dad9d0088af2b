"""Named feature groups, so classifiers can be trained on subsets.

A group spec is a name or names joined by ``+``: ``"all"``, ``"face"`` (the
paper's "only facial": the 468 × 3 mesh coordinates, 1,404 columns),
``"face+blendshapes"``, ``"all+distance"``. ``distance`` is a derived group
(:mod:`sayhi.schema._distance`): it is computed from the stored landmarks, never
stored itself.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sayhi.errors import SchemaError
from sayhi.schema._distance import DISTANCE_COLUMNS, DistanceOptions, distance_features
from sayhi.schema._layout import FEATURE_COLUMNS, HAND_COLUMNS, LAYOUT

__all__ = ["GROUPS", "FeatureSelection", "parse_groups"]

_INDEX = {name: i for i, name in enumerate(FEATURE_COLUMNS)}

#: Stored groups by name, each the tuple of its columns.
GROUPS: dict[str, tuple[str, ...]] = {
    "all": FEATURE_COLUMNS,
    **{p.name: p.columns for p in LAYOUT},
    "hands": HAND_COLUMNS,
}
DERIVED_GROUPS = ("distance",)


@dataclass(frozen=True)
class FeatureSelection:
    """Which columns a model reads: stored columns and, optionally, distance.

    ``transform`` maps full feature rows ``(N, N_FEATURES)`` to the model's input
    ``(N, n_columns)``; it is what training and live inference both call, so a
    model always sees the same columns in the same order.
    """

    spec: str
    indices: tuple[int, ...]
    with_distance: bool
    distance: DistanceOptions = DistanceOptions()

    @property
    def columns(self) -> tuple[str, ...]:
        stored = tuple(FEATURE_COLUMNS[i] for i in self.indices)
        return stored + (DISTANCE_COLUMNS if self.with_distance else ())

    @property
    def n_columns(self) -> int:
        return len(self.indices) + (len(DISTANCE_COLUMNS) if self.with_distance else 0)

    def transform(self, rows: np.ndarray) -> np.ndarray:
        """Select (and derive) the model's columns from full feature rows.

        Parameters
        ----------
        rows : ndarray of shape (N, N_FEATURES) or (N_FEATURES,)

        Returns
        -------
        ndarray of shape (N, n_columns), float32
        """
        rows = np.asarray(rows, dtype=np.float32)
        if rows.ndim == 1:
            rows = rows[None, :]
        if rows.shape[-1] != len(FEATURE_COLUMNS):
            raise SchemaError(
                f"feature rows must have {len(FEATURE_COLUMNS)} columns, got {rows.shape[-1]}"
            )
        out = rows if len(self.indices) == len(FEATURE_COLUMNS) else rows[:, self.indices]
        if self.with_distance:
            out = np.concatenate([out, distance_features(rows, self.distance)], axis=1)
        return out


def parse_groups(spec: str, distance: DistanceOptions | None = None) -> FeatureSelection:
    """Parse a group spec such as ``"face+blendshapes"`` into a selection.

    Raises
    ------
    SchemaError
        If a name is not a known group.
    """
    names = [part.strip() for part in str(spec).split("+") if part.strip()]
    if not names:
        raise SchemaError(f"feature group spec is empty; use one of {_known()}")
    unknown = [n for n in names if n not in GROUPS and n not in DERIVED_GROUPS]
    if unknown:
        raise SchemaError(f"unknown feature group {unknown[0]!r} in {spec!r}; known: {_known()}")
    stored = [n for n in names if n in GROUPS]
    wanted = {_INDEX[c] for n in stored for c in GROUPS[n]}
    indices = tuple(sorted(wanted))
    return FeatureSelection(
        spec="+".join(names),
        indices=indices,
        with_distance="distance" in names,
        distance=distance or DistanceOptions(),
    )


def _known() -> str:
    return ", ".join([*GROUPS, *DERIVED_GROUPS])
