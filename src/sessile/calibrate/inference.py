"""What the trial store says about the fitted parameters: an emulated synthetic likelihood,
its posterior, intervals, identifiability, sensitivities, and posterior-predictive draws
(docs/model.md "Calibration", "Intervals").

**Coordinates.** A fitted parameter p with range [low, high] is mapped to u in [0, 1]:
u = (ln p - ln low)/(ln high - ln low) on a log scale, (p - low)/(high - low) otherwise.
The prior is uniform in u (uniform in ln p for a log-scale parameter).

**Statistics.** The inference works on g(x): ln x for the domain sizes (``*_size``,
>= 1 cell, skewed, with a spread that grows with the mean) and x for the others.

**Likelihood.** For a real colony r of N cells with (transformed) statistics y_r, one
simulated colony at theta has statistics x ~ Normal(m_N(theta), Sigma_N): the synthetic
likelihood of Wood (2010). Sigma_N is the seed-to-seed covariance pooled over the
trials of least distance (deviations of each seed from its trial's mean, K/(K - 1)
corrected), shrunk towards its diagonal by the Ledoit-Wolf estimate, scaled by the
Hartlap factor (dof - 1)/(dof - S - 2) (the inverse of an estimated covariance
overstates the precision; with ~20 trials of 3 seeds the factor is ~2), with the
diagonal raised to the floor of the distance (``spread_floor``). m_N(theta) is not known between
trials: one Gaussian process per statistic (scikit-learn; ARD squared-exponential kernel
plus white noise, hyperparameters by maximum marginal likelihood) is fitted to the trial
means, and its variance v_s(theta) where the trials are sparse is added to Sigma_N's
diagonal (Wilkinson 2014; Meeds and Welling 2014, "GPS-ABC"). So

    ln L(theta) = sum_r ln Normal(y_r; m_r(theta), Sigma_r + diag v_r(theta)),

the real colonies taken as independent (frames of one time-lapse are not, so their
joint intervals are narrower than they should be).

**Posterior.** ln L is evaluated on samples of u: uniform first, then up to
:data:`ROUNDS` rounds of adaptive importance sampling with a proposal of a truncated
normal fitted to the weighted samples (covariance x 2) mixed with the uniform prior
(weight :data:`DEFENSIVE`). Intervals are the weighted quantiles (1 - level)/2 and
(1 + level)/2 of each marginal. A parameter whose interval spans more than
:data:`UNDETERMINED_FRACTION` of its range in u is *not determined* by the data.

**Sensitivity.** d m_s / d u_j / sigma_s at the posterior median (central differences
of the emulator mean, step :data:`SENSITIVITY_STEP` in u): how many seed-to-seed spreads
statistic s moves when parameter j crosses its whole range, locally.

Everything is deterministic given the trial records and a seed, so a re-run of a
finished calibration reproduces its intervals and its posterior-predictive candidates.
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError
from .statistics import spread_floor

__all__ = ["to_unit", "from_unit", "transform_statistic", "Posterior", "infer", "weighted_quantile",
           "pooled_covariance", "hartlap_inflation", "MIN_TRIALS", "UNDETERMINED_FRACTION"]

#: Fewest successful trials the intervals are computed from.
MIN_TRIALS = 4
#: At most this many trials (those of least distance) train the emulator: a GP costs O(n^3).
MAX_TRAIN = 300
#: Trials of least distance whose seed-to-seed deviations give Sigma (at least 10, or all).
COVARIANCE_FRACTION = 0.5
#: An interval wider than this fraction of the range (in u) means "not determined".
UNDETERMINED_FRACTION = 0.5
#: Importance-sampling rounds after the uniform one, samples per round, target effective sample size.
ROUNDS = 4
SAMPLES = 8000
TARGET_ESS = 2000.0
#: Weight of the uniform prior in the proposal mixture (keeps the weights bounded).
DEFENSIVE = 0.2
#: Central-difference step in u of the sensitivities.
SENSITIVITY_STEP = 0.05


def to_unit(params, values: np.ndarray) -> np.ndarray:
    """Parameter values (M, P) -> u in [0, 1] (M, P), ``params`` the P :class:`FitParameter`."""
    values = np.atleast_2d(np.asarray(values, dtype=np.float64))
    out = np.empty_like(values)
    for j, p in enumerate(params):
        if p.log:
            out[:, j] = (np.log(values[:, j]) - math.log(p.low)) / (math.log(p.high) - math.log(p.low))
        else:
            out[:, j] = (values[:, j] - p.low) / (p.high - p.low)
    return out


def from_unit(params, u: np.ndarray) -> np.ndarray:
    """u in [0, 1] (M, P) -> parameter values (M, P); the inverse of :func:`to_unit`."""
    u = np.atleast_2d(np.asarray(u, dtype=np.float64))
    out = np.empty_like(u)
    for j, p in enumerate(params):
        if p.log:
            out[:, j] = np.exp(math.log(p.low) + u[:, j] * (math.log(p.high) - math.log(p.low)))
        else:
            out[:, j] = p.low + u[:, j] * (p.high - p.low)
    return out


def _is_size(name: str) -> bool:
    return name.endswith("_size")


def transform_statistic(name: str, x):
    """g(x): ln x for a domain size (``*_size``, >= 1), x otherwise (module docstring)."""
    x = np.asarray(x, dtype=np.float64)
    return np.log(np.maximum(x, 1e-12)) if _is_size(name) else x


def _floor(name: str, real_value: float) -> float:
    """The distance's spread floor in g units: relative for a size (d ln x = dx / x)."""
    if _is_size(name):
        return spread_floor(1.0, 0.0) if real_value > 0 else spread_floor(0.0, 0.0)
    return spread_floor(real_value, 0.0)


def weighted_quantile(x: np.ndarray, w: np.ndarray, q) -> np.ndarray:
    """Quantiles ``q`` of samples ``x`` (M,) with weights ``w`` (M,) (the inverse of the
    weighted empirical distribution function, midpoint convention)."""
    order = np.argsort(x)
    x, w = np.asarray(x)[order], np.asarray(w, dtype=np.float64)[order]
    cdf = (np.cumsum(w) - 0.5 * w) / w.sum()
    return np.interp(q, cdf, x)


def hartlap_inflation(dof: int, dim: int) -> float:
    """(dof - 1)/(dof - dim - 2): the factor that makes the inverse of a covariance estimated
    with ``dof`` degrees of freedom in ``dim`` dimensions an unbiased precision (Hartlap,
    Simon and Schneider 2007); capped at 10 when dof <= dim + 3."""
    return (dof - 1) / (dof - dim - 2) if dof > dim + 3 else 10.0


def pooled_covariance(per_seed: np.ndarray) -> np.ndarray:
    """The seed-to-seed covariance (S, S) pooled over trials from ``per_seed`` (T, K, S):
    deviations from each trial's mean with K - 1 degrees of freedom per trial, shrunk
    towards the diagonal (Ledoit-Wolf, on the standardised deviations)."""
    from sklearn.covariance import ledoit_wolf

    t, k, s = per_seed.shape
    dev = (per_seed - per_seed.mean(axis=1, keepdims=True)).reshape(t * k, s)
    scale = np.sqrt(np.mean(dev ** 2, axis=0))
    scale = np.where(scale > 0, scale, 1.0)
    shrunk, _ = ledoit_wolf(dev / scale, assume_centered=True)
    # ledoit_wolf divides by the T*K deviations while only T*(K - 1) of them are free
    return shrunk * (k / (k - 1)) * np.outer(scale, scale)


class _Emulator:
    """One GP per statistic of the trial means (T, S) at u (T, P), in units of sigma_s."""

    def __init__(self, u: np.ndarray, means: np.ndarray, sigma: np.ndarray, seeds: int):
        from sklearn.exceptions import ConvergenceWarning
        from sklearn.gaussian_process import GaussianProcessRegressor
        from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel

        self.sigma = sigma
        self.models = []
        # normalize_y divides the targets by their std (ddof = 0): the white noise is in those units
        self.y_std = []
        p = u.shape[1]
        for s in range(means.shape[1]):
            y = means[:, s] / sigma[s]
            # the noise of a K-seed mean in units of one seed's spread is 1/K: the start value
            kernel = (ConstantKernel(1.0, (1e-4, 1e4)) * RBF(np.full(p, 0.3), (0.02, 50.0))
                      + WhiteKernel(1.0 / seeds, (1e-6, 1e2)))
            gp = GaussianProcessRegressor(kernel, normalize_y=True, n_restarts_optimizer=0, random_state=0)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", ConvergenceWarning)
                gp.fit(u, y)
            self.models.append(gp)
            self.y_std.append(float(np.std(y)) or 1.0)

    def predict(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Mean (M, S) and variance of the mean (M, S) in the statistics' g units."""
        mean = np.empty((u.shape[0], len(self.models)))
        var = np.empty_like(mean)
        for s, gp in enumerate(self.models):
            m, sd = gp.predict(u, return_std=True)
            noise = gp.kernel_.k2.noise_level * self.y_std[s] ** 2
            mean[:, s] = m * self.sigma[s]
            var[:, s] = np.maximum(sd ** 2 - noise, 0.0) * self.sigma[s] ** 2
        return mean, var


@dataclass
class _RealModel:
    label: str
    n: int
    y: np.ndarray  # (S,) g of the real statistics
    cov: np.ndarray  # (S, S)
    emulator: _Emulator
    sigma: np.ndarray  # (S,) sqrt of cov's diagonal


@dataclass
class Posterior:
    """The posterior of a calibration (module docstring).

    ``u`` (M, P) samples in unit coordinates with normalised weights ``w`` (M,);
    ``low``, ``median``, ``high`` (P,) the interval ends and median in parameter units;
    ``width`` (P,) the interval's fraction of the range in u; ``sensitivity``
    {label: (S, P)} in seed spreads per range; ``ess`` the effective sample size.
    """

    params: list
    names: list[str]
    level: float
    u: np.ndarray
    w: np.ndarray
    low: np.ndarray
    median: np.ndarray
    high: np.ndarray
    width: np.ndarray
    sensitivity: dict
    ess: float
    n_trials: int
    models: list = field(default_factory=list, repr=False)

    @property
    def determined(self) -> np.ndarray:
        """(P,) bool: the interval spans at most UNDETERMINED_FRACTION of the range in u."""
        return self.width <= UNDETERMINED_FRACTION

    def draws(self, count: int, rng: np.random.Generator) -> np.ndarray:
        """``count`` parameter vectors (count, P) resampled from the weighted samples (systematic)."""
        if count <= 0:
            return np.empty((0, len(self.params)))
        positions = (rng.random() + np.arange(count)) / count
        idx = np.searchsorted(np.cumsum(self.w), positions, side="left")
        idx = np.minimum(idx, self.w.size - 1)
        return from_unit(self.params, self.u[idx])

    def log_likelihood(self, u: np.ndarray) -> np.ndarray:
        return _log_likelihood(self.models, u)


def _log_likelihood(models: list[_RealModel], u: np.ndarray) -> np.ndarray:
    total = np.zeros(u.shape[0])
    for m in models:
        mean, var = m.emulator.predict(u)
        cov = m.cov[None, :, :] + var[:, :, None] * np.eye(m.y.size)[None, :, :]
        chol = np.linalg.cholesky(cov)
        r = (m.y[None, :] - mean)[:, :, None]
        z = np.linalg.solve(chol, r)[:, :, 0]
        logdet = 2.0 * np.log(np.diagonal(chol, axis1=1, axis2=2)).sum(axis=1)
        total += -0.5 * (np.sum(z * z, axis=1) + logdet + m.y.size * math.log(2 * math.pi))
    return total


def _ess(w: np.ndarray) -> float:
    return float(w.sum() ** 2 / np.sum(w ** 2))


def _normalise(logw: np.ndarray) -> np.ndarray:
    w = np.exp(logw - logw.max())
    return w / w.sum()


def _sample(models, p: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Adaptive importance sampling of the posterior on [0, 1]^p: (u (M, p), weights (M,))."""
    from scipy.stats import multivariate_normal

    u = rng.random((SAMPLES, p))
    logw = _log_likelihood(models, u)
    w = _normalise(logw)
    for _ in range(ROUNDS):
        if _ess(w) >= TARGET_ESS:
            break
        mu = w @ u
        cov = 2.0 * np.cov(u.T, aweights=w, ddof=0).reshape(p, p) + 1e-6 * np.eye(p)
        mvn = multivariate_normal(mu, cov, allow_singular=True)
        # the normal's mass inside the cube, and draws from it by rejection
        raw = mvn.rvs(size=8 * SAMPLES, random_state=rng).reshape(-1, p)
        inside = np.all((raw >= 0) & (raw <= 1), axis=1)
        mass = max(inside.mean(), 1e-12)
        pool = raw[inside]
        n_normal = min(int(round((1 - DEFENSIVE) * SAMPLES)), pool.shape[0])
        new = np.vstack([pool[:n_normal], rng.random((SAMPLES - n_normal, p))])
        q = DEFENSIVE + (1 - DEFENSIVE) * mvn.pdf(new).reshape(-1) / mass
        logw_new = _log_likelihood(models, new) - np.log(q)
        w_new = _normalise(logw_new)
        if _ess(w_new) > _ess(w):
            u, w = new, w_new
        else:
            break
    return u, w


def _trial_arrays(trials, params, names, n: int):
    """(u (T, P), per-seed g-statistics (T, K, S), distance (T,)) of the successful trials at N = n."""
    ok = [r for r in trials if r["state"] == "ok" and math.isfinite(r.get("distance", math.inf))
          and r.get("seeds_results")]
    ok.sort(key=lambda r: (r["distance"], r["key"]))
    if not ok:
        return np.empty((0, len(params))), np.empty((0, 0, len(names))), np.empty(0)
    values = np.array([[r["params"][p.key] for p in params] for r in ok])
    per_seed = np.array([[[transform_statistic(s, sr["results"][str(n)]["stats"][s]) for s in names]
                          for sr in r["seeds_results"]] for r in ok])
    return to_unit(params, values), per_seed, np.array([r["distance"] for r in ok])


def _sensitivity(model: _RealModel, at: np.ndarray) -> np.ndarray:
    p = at.size
    out = np.empty((model.y.size, p))
    for j in range(p):
        lo, hi = at.copy(), at.copy()
        lo[j] = max(at[j] - SENSITIVITY_STEP, 0.0)
        hi[j] = min(at[j] + SENSITIVITY_STEP, 1.0)
        m, _ = model.emulator.predict(np.vstack([lo, hi]))
        out[:, j] = (m[1] - m[0]) / (hi[j] - lo[j]) / model.sigma
    return out


def infer(trials, params, reals, names, *, level: float = 0.9, seed: int = 0) -> Posterior | None:
    """The posterior of the fitted ``params`` given the trial records ``trials`` and the
    real colonies ``reals`` ((label, N, statistics) triples), over statistics ``names``.

    Returns None when fewer than :data:`MIN_TRIALS` trials succeeded, or with one seed
    per trial (no seed-to-seed covariance). ``level`` in (0, 1) is the interval's
    probability; ``seed`` seeds the importance sampling.
    """
    if not 0.0 < level < 1.0:
        raise InputError(f"--level: {level!r} is outside (0, 1)")
    from threadpoolctl import threadpool_limits

    # matrices of a few hundred rows: a multi-threaded BLAS only contends for the cores the
    # workers use (a 180 x 180 Cholesky took 50 ms on two busy cores, 0.3 ms on one thread)
    with threadpool_limits(1):
        return _infer(trials, params, reals, names, level, seed)


def _infer(trials, params, reals, names, level, seed):
    rng = np.random.default_rng([int(seed), 23])
    models = []
    n_trials = 0
    for label, n, real in reals:
        u, per_seed, _ = _trial_arrays(trials, params, names, n)
        n_trials = u.shape[0]
        if u.shape[0] < MIN_TRIALS or per_seed.shape[1] < 2:
            return None
        y = np.array([float(transform_statistic(s, real[s])) for s in names])
        keep = max(10, int(math.ceil(COVARIANCE_FRACTION * per_seed.shape[0])))
        cov = pooled_covariance(per_seed[:keep])
        cov = cov * hartlap_inflation(min(keep, per_seed.shape[0]) * (per_seed.shape[1] - 1), len(names))
        floor = np.array([_floor(s, real[s]) for s in names])
        diag = np.diag(cov).copy()
        cov = cov + np.diag(np.maximum(floor ** 2 - diag, 0.0))
        sigma = np.sqrt(np.diag(cov))
        train = slice(0, MAX_TRAIN)
        emulator = _Emulator(u[train], per_seed[train].mean(axis=1), sigma, per_seed.shape[1])
        models.append(_RealModel(label, n, y, cov, emulator, sigma))
    p = len(params)
    u, w = _sample(models, p, rng)
    lo_q, hi_q = (1.0 - level) / 2.0, (1.0 + level) / 2.0
    ul = np.array([weighted_quantile(u[:, j], w, lo_q) for j in range(p)])
    um = np.array([weighted_quantile(u[:, j], w, 0.5) for j in range(p)])
    uh = np.array([weighted_quantile(u[:, j], w, hi_q) for j in range(p)])
    sens = {m.label: _sensitivity(m, um) for m in models}
    return Posterior(params=list(params), names=list(names), level=float(level), u=u, w=w,
                     low=from_unit(params, ul[None])[0], median=from_unit(params, um[None])[0],
                     high=from_unit(params, uh[None])[0], width=uh - ul, sensitivity=sens, ess=_ess(w),
                     n_trials=n_trials, models=models)
