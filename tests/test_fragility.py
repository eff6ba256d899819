"""Fragility fitting recovers known lognormal parameters from synthetic capacities and stripes."""

import numpy as np
import pytest

from dobc_mj.evaluation.fragility import fit_capacities, fit_stripes

THETA, BETA = 0.6, 0.4


def test_capacities_without_censoring_give_the_closed_form_mle():
    rng = np.random.default_rng(1)
    caps = THETA * np.exp(BETA * rng.standard_normal(4000))
    fit = fit_capacities(caps)
    assert fit.theta == pytest.approx(np.exp(np.mean(np.log(caps))))
    assert fit.beta == pytest.approx(np.std(np.log(caps)))
    assert fit.theta == pytest.approx(THETA, rel=0.03) and fit.beta == pytest.approx(BETA, rel=0.05)
    assert fit.probability(THETA) == pytest.approx(0.5, abs=0.02)


def test_censored_capacities_are_not_biased():
    rng = np.random.default_rng(2)
    caps = THETA * np.exp(BETA * rng.standard_normal(4000))
    limit = 0.8  # traced up to 0.8: ~24 % never reach the limit state there
    cens = [None if c > limit else c for c in caps]
    fit = fit_capacities(cens, [limit] * len(cens))
    assert fit.censored == int(np.sum(caps > limit)) > 500
    assert fit.theta == pytest.approx(THETA, rel=0.03) and fit.beta == pytest.approx(BETA, rel=0.06)
    naive = fit_capacities([c for c in cens if c is not None])  # dropping them would bias both
    assert naive.theta < 0.95 * THETA and naive.beta < 0.9 * BETA


def test_multi_stripe_binomial_mle():
    rng = np.random.default_rng(3)
    im = np.array([0.2, 0.35, 0.5, 0.65, 0.8, 1.0, 1.3, 1.7])
    n = np.full(im.size, 400)
    from scipy.stats import norm

    z = rng.binomial(n, norm.cdf(np.log(im / THETA) / BETA))
    fit = fit_stripes(im, n, z)
    assert fit.theta == pytest.approx(THETA, rel=0.04) and fit.beta == pytest.approx(BETA, rel=0.1)
    assert fit.n == n.sum()


def test_bad_fragility_data_is_refused():
    with pytest.raises(ValueError, match="at least two observed"):
        fit_capacities([0.5, None], [1.0, 1.0])
    with pytest.raises(ValueError, match="censored but its traced IM"):
        fit_capacities([0.5, 0.6, None])
    with pytest.raises(ValueError, match="no exceedance"):
        fit_stripes([0.1, 0.2], [10, 10], [0, 0])
