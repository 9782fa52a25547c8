"""``sessile calibrate``: fit model parameters to real colonies by summary statistics.

- :mod:`.statistics`: the summary statistics of a colony and the distance;
- :mod:`.search`: fitted parameters, candidate configs, the trial store, the optuna TPE loop;
- :mod:`.report`: best.toml, trials.csv, statistics.csv, figures, summary.
"""
from .search import Calibration, FitParameter, calibrate, parse_fit
from .statistics import colony_statistics, distance, statistic_names

__all__ = ["calibrate", "Calibration", "FitParameter", "parse_fit", "colony_statistics", "distance",
           "statistic_names"]
