"""Fragility curves: P(limit state exceeded | IM = x) = Φ(ln(x / θ) / β), fitted by maximum likelihood.

Two kinds of data (Baker 2015, "Efficient analytical fragility function fitting using dynamic structural
analysis"):

* **capacities** from an IDA — each record's IM at which the limit state is first reached; a record that
  never reaches it within the traced range is *right-censored* at the highest IM traced. Without censoring
  the MLE is closed form (θ = exp(mean ln x), β = std ln x with 1/N); with censoring it is maximised
  numerically (:func:`fit_capacities`).
* **multi-stripe** — at each IM level x_j, n_j motions were run and z_j exceeded the limit state; the
  binomial likelihood Π C(n_j, z_j) p_j^z_j (1 − p_j)^(n_j − z_j), p_j = Φ(ln(x_j/θ)/β), is maximised
  (:func:`fit_stripes`).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

__all__ = ["LognormalFragility", "fit_capacities", "fit_stripes"]


@dataclass(frozen=True)
class LognormalFragility:
    """A lognormal fragility curve.

    Attributes
    ----------
    theta : float
        Median capacity (IM units).
    beta : float
        Dispersion (standard deviation of ln capacity).
    n : int
        Observations the fit used (records, or episodes for stripes).
    censored : int
        Of them, right-censored.
    method : str
    """

    theta: float
    beta: float
    n: int
    censored: int = 0
    method: str = "mle"

    def probability(self, im) -> np.ndarray:
        """P(exceedance | IM = ``im``)."""
        from scipy.stats import norm

        im = np.asarray(im, float)
        with np.errstate(divide="ignore"):
            return norm.cdf(np.log(im / self.theta) / self.beta)

    def to_dict(self) -> dict:
        return asdict(self)


def _neg_loglik_censored(params, ln_obs, ln_cens):
    from scipy.stats import norm

    mu, log_beta = params
    beta = math.exp(log_beta)
    ll = np.sum(norm.logpdf(ln_obs, mu, beta))
    if ln_cens.size:
        ll += np.sum(norm.logsf(ln_cens, mu, beta))
    return -ll


def fit_capacities(capacities, censored_at=None) -> LognormalFragility:
    """MLE lognormal fit of IM capacities, some possibly right-censored.

    Parameters
    ----------
    capacities : sequence of float or None
        IM capacity per record; None (or inf) = not reached.
    censored_at : sequence of float, optional
        For each None, the IM up to which that record was traced (required when there are censored ones).

    Raises
    ------
    ValueError
        Fewer than two observed capacities, or a censored record without its traced IM.
    """
    from scipy.optimize import minimize

    caps = list(capacities)
    cens = [] if censored_at is None else list(censored_at)
    obs, lim = [], []
    for i, c in enumerate(caps):
        if c is None or not math.isfinite(float(c)):
            if i >= len(cens) or cens[i] is None or not (float(cens[i]) > 0):
                raise ValueError(f"capacity {i} is censored but its traced IM is not given")
            lim.append(float(cens[i]))
        else:
            if not float(c) > 0:
                raise ValueError(f"capacity {i} must be positive, got {c!r}")
            obs.append(float(c))
    if len(obs) < 2:
        raise ValueError(f"a lognormal fit needs at least two observed capacities, got {len(obs)}")
    ln_obs, ln_cens = np.log(obs), np.log(lim) if lim else np.empty(0)
    mu0, beta0 = float(np.mean(ln_obs)), float(np.std(ln_obs))
    if not lim:  # the closed-form MLE
        return LognormalFragility(math.exp(mu0), beta0, len(obs), 0, "mle (closed form)")
    res = minimize(_neg_loglik_censored, x0=[mu0, math.log(max(beta0, 1e-3))], args=(ln_obs, ln_cens),
                   method="Nelder-Mead", options={"xatol": 1e-10, "fatol": 1e-12, "maxiter": 4000})  # fmt: skip
    mu, log_beta = res.x
    return LognormalFragility(math.exp(mu), math.exp(log_beta), len(obs) + len(lim), len(lim), "mle (censored)")


def fit_stripes(im, n_runs, n_exceed) -> LognormalFragility:
    """MLE lognormal fit of multi-stripe data: at ``im[j]``, ``n_exceed[j]`` of ``n_runs[j]`` exceeded.

    Raises
    ------
    ValueError
        Mismatched lengths, non-positive IM, counts out of range, or data that cannot fix both parameters
        (e.g. no exceedance at all).
    """
    from scipy.optimize import minimize
    from scipy.stats import binom, norm

    x, n, z = (np.asarray(a, float) for a in (im, n_runs, n_exceed))
    if not (x.shape == n.shape == z.shape and x.ndim == 1 and x.size >= 2):
        raise ValueError("im, n_runs and n_exceed must be 1-D of the same length ≥ 2")
    if np.any(x <= 0) or np.any(n < 1) or np.any(z < 0) or np.any(z > n):
        raise ValueError("stripes need IM > 0, n_runs ≥ 1 and 0 ≤ n_exceed ≤ n_runs")
    if z.sum() == 0 or z.sum() == n.sum():
        raise ValueError("stripes with no exceedance (or only exceedances) cannot fix a fragility curve")

    def nll(params):
        mu, log_beta = params
        p = norm.cdf((np.log(x) - mu) / math.exp(log_beta))
        return -np.sum(binom.logpmf(z, n, np.clip(p, 1e-300, 1 - 1e-16)))

    frac = z / n
    inside = (frac > 0) & (frac < 1)
    mu0 = float(np.mean(np.log(x[inside]))) if inside.any() else float(np.mean(np.log(x)))
    best = None
    for beta0 in (0.2, 0.4, 0.8):  # a few starts: the likelihood is flat far from the data
        res = minimize(nll, x0=[mu0, math.log(beta0)], method="Nelder-Mead",
                       options={"xatol": 1e-10, "fatol": 1e-12, "maxiter": 4000})  # fmt: skip
        if best is None or res.fun < best.fun:
            best = res
    mu, log_beta = best.x
    return LognormalFragility(math.exp(mu), math.exp(log_beta), int(n.sum()), 0, "mle (multi-stripe)")
