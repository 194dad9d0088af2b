"""Human pose forecasting: the paper's BlockRNN (10 frames in, 5 out) and baselines.

The timing classifier forecasts the next 0.5 s of features and lets the action
classifier classify the forecast. Three forecasters share one interface:

- :class:`BlockRNNForecaster`, the paper's model, trained with darts and run
  as a plain torch network (no darts per-call overhead);
- :class:`ZeroVelocityForecaster` (repeat the last frame) and
  :class:`ConstantVelocityForecaster` (keep the last velocity), the baselines
  a learned forecaster must beat to be worth its cost.

:func:`forecast_errors` scores any of them on every window of a set of
interactions; :func:`save_forecaster` / :func:`load_forecaster` keep them in
model folders (manifest + safetensors; loading needs neither pickle nor darts).

Example
-------
>>> f = BlockRNNForecaster(n_epochs=20).fit(train_series)      # doctest: +SKIP
>>> f.predict(last_10_frames).shape                            # doctest: +SKIP
(5, N_FEATURES)
"""

from sayhi.models._forecast_io import load_forecaster, save_forecaster
from sayhi.models._forecast_metrics import ForecastScores, forecast_errors
from sayhi.models._forecast_models import (
    BlockRNNForecaster,
    ConstantVelocityForecaster,
    Forecaster,
    ZeroVelocityForecaster,
)

__all__ = [
    "BlockRNNForecaster",
    "ConstantVelocityForecaster",
    "ForecastScores",
    "Forecaster",
    "ZeroVelocityForecaster",
    "forecast_errors",
    "load_forecaster",
    "save_forecaster",
]
