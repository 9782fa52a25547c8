"""``sessile calibrate``: fit model parameters to real colonies by summary statistics.

- :mod:`.statistics`: the summary statistics of a colony and the distance;
- :mod:`.search`: fitted parameters, candidate configs, the trial store, the optuna TPE loop;
- :mod:`.inference`: the posterior over the trial store: intervals, identifiability,
  sensitivities, posterior-predictive draws;
- :mod:`.report`: best.toml, trials.csv, statistics.csv, intervals.csv, sensitivity.csv,
  ppc.csv, figures, summary.
"""
from .inference import Posterior, infer
from .search import Calibration, FitParameter, calibrate, parse_fit
from .statistics import colony_statistics, distance, statistic_names

__all__ = ["calibrate", "Calibration", "FitParameter", "parse_fit", "infer", "Posterior", "colony_statistics",
           "distance", "statistic_names"]
