"""POD fits from hit/miss data (MIL-HDBK-1823A), against scipy references and closed forms."""

import math

import numpy as np
import pytest
from scipy import optimize, special, stats

from bladejax._readings._pod import LogLogisticLink, LogNormalLink, PODFit, fit_pod

MU_TRUE = math.log(1.0e-3)  # a50 = 1 mm
SIGMA_TRUE = 0.3
LINKS = {"loglogistic": LogLogisticLink(), "lognormal": LogNormalLink()}


def _cdf(name, z):
    return special.expit(z) if name == "loglogistic" else stats.norm.cdf(z)


def _simulate(name, n, seed, mu=MU_TRUE, sigma=SIGMA_TRUE):
    rng = np.random.default_rng(seed)
    a = np.exp(rng.uniform(math.log(0.2e-3), math.log(5e-3), n))
    hits = rng.random(n) < _cdf(name, (np.log(a) - mu) / sigma)
    return a, hits


def _reference_nll(name, a, hits):
    x, y = np.log(a), hits.astype(float)

    def nll(beta):
        eta = beta[0] + beta[1] * x
        if name == "loglogistic":
            return -np.sum(y * special.log_expit(eta) + (1 - y) * special.log_expit(-eta))
        return -np.sum(y * stats.norm.logcdf(eta) + (1 - y) * stats.norm.logcdf(-eta))

    return nll


@pytest.mark.parametrize("name", LINKS)
def test_recovers_known_parameters(name):
    a, hits = _simulate(name, 2000, seed=1)
    fit = fit_pod(a, hits, link=LINKS[name])
    assert isinstance(fit, PODFit)
    se_mu, se_sigma = fit.standard_errors
    assert abs(fit.mu - MU_TRUE) < 3 * se_mu
    assert abs(fit.sigma - SIGMA_TRUE) < 3 * se_sigma
    assert fit.n_inspections == 2000 and fit.n_hits == int(hits.sum())


@pytest.mark.parametrize("name", LINKS)
def test_mle_and_covariance_match_scipy(name):
    a, hits = _simulate(name, 500, seed=2)
    fit = fit_pod(a, hits, link=LINKS[name])
    nll = _reference_nll(name, a, hits)
    x0 = np.array([-MU_TRUE / 0.5, 1 / 0.5])
    ref = optimize.minimize(nll, x0, method="Nelder-Mead",
                            options={"xatol": 1e-10, "fatol": 1e-13, "maxiter": 20000})
    np.testing.assert_allclose(fit.beta, ref.x, rtol=1e-6)
    assert fit.log_likelihood == pytest.approx(-ref.fun, abs=1e-8)
    # Observed information by central differences of the independent log-likelihood.
    h = 1e-4 * np.abs(fit.beta)
    hess = np.empty((2, 2))
    for i in range(2):
        for j in range(2):
            ei, ej = np.eye(2)[i] * h[i], np.eye(2)[j] * h[j]
            hess[i, j] = (nll(fit.beta + ei + ej) - nll(fit.beta + ei - ej)
                          - nll(fit.beta - ei + ej) + nll(fit.beta - ei - ej)) / (4 * h[i] * h[j])
    np.testing.assert_allclose(fit.beta_covariance, np.linalg.inv(hess), rtol=1e-4)
    # (μ, σ) = (−β0/β1, 1/β1) and the delta-method covariance.
    b0, b1 = fit.beta
    assert fit.mu == pytest.approx(-b0 / b1, rel=1e-14)
    assert fit.sigma == pytest.approx(1 / b1, rel=1e-14)
    jac = np.array([[-1 / b1, b0 / b1**2], [0, -1 / b1**2]])
    np.testing.assert_allclose(fit.covariance, jac @ fit.beta_covariance @ jac.T, rtol=1e-12)


@pytest.mark.parametrize("name", LINKS)
def test_sizes_and_bounds(name):
    a, hits = _simulate(name, 2000, seed=3)
    fit = fit_pod(a, hits, link=LINKS[name])
    q90 = math.log(9.0) if name == "loglogistic" else stats.norm.ppf(0.9)
    assert fit.a90 == pytest.approx(math.exp(fit.mu + fit.sigma * q90), rel=1e-12)
    assert fit.a50 == pytest.approx(math.exp(fit.mu), rel=1e-12)
    assert fit.pod(fit.a90) == pytest.approx(0.9, abs=1e-12)
    np.testing.assert_allclose(fit.pod([fit.a50, 1e-9, 1.0]), [0.5, 0.0, 1.0], atol=1e-12)
    # a90/95 is where the Wald lower band reaches 0.9: root-find it independently.
    z = stats.norm.ppf(0.95)
    v = fit.beta_covariance

    def band_minus_090(x):
        se = math.sqrt(v[0, 0] + 2 * x * v[0, 1] + x**2 * v[1, 1])
        return _cdf(name, fit.beta[0] + fit.beta[1] * x - z * se) - 0.9

    x95 = optimize.brentq(band_minus_090, math.log(fit.a90), math.log(1.0), xtol=1e-14)
    assert fit.a90_95 == pytest.approx(math.exp(x95), rel=1e-10)
    assert fit.a90_95 > fit.a90
    assert fit.pod_lower(fit.a90_95) == pytest.approx(0.9, abs=1e-12)
    sizes = np.geomspace(0.2e-3, 5e-3, 7)
    assert np.all(fit.pod_lower(sizes) < fit.pod(sizes))


@pytest.mark.parametrize("name", LINKS)
def test_band_shrinks_with_more_data(name):
    widths = []
    for n in (200, 2000, 20000):
        fit = fit_pod(*_simulate(name, n, seed=4), link=LINKS[name])
        widths.append(math.log(fit.a90_95 / fit.a90))
    assert widths[0] > widths[1] > widths[2] > 0
    # Wald width ∝ 1/√n: a factor √10 per step, within sampling noise.
    assert 2.0 < widths[1] / widths[2] < 5.0


def test_repeated_sizes_are_counts():
    a, hits = _simulate("loglogistic", 300, seed=5)
    once = fit_pod(a, hits)
    twice = fit_pod(np.concatenate([a, a]), np.concatenate([hits, hits]))
    np.testing.assert_allclose(twice.beta, once.beta, rtol=1e-10)
    np.testing.assert_allclose(twice.beta_covariance, once.beta_covariance / 2, rtol=1e-8)
    # Few distinct sizes with many inspections each (a 1823A-style specimen set).
    rng = np.random.default_rng(6)
    sizes = np.repeat(np.geomspace(0.3e-3, 3e-3, 8), 40)
    hits = rng.random(sizes.size) < special.expit((np.log(sizes) - MU_TRUE) / SIGMA_TRUE)
    fit = fit_pod(sizes, hits)
    assert abs(fit.mu - MU_TRUE) < 4 * fit.standard_errors[0]


def test_not_identifiable_data_raise():
    a = np.array([1e-3, 2e-3, 3e-3, 4e-3])
    with pytest.raises(ValueError, match="all 4 inspections are hits"):
        fit_pod(a, [True] * 4)
    with pytest.raises(ValueError, match="all 4 inspections are misses"):
        fit_pod(a, [False] * 4)
    with pytest.raises(ValueError, match="separated by size"):
        fit_pod(a, [False, False, True, True])
    with pytest.raises(ValueError, match="separated by size"):  # quasi-complete: tie at 2 mm
        fit_pod([1e-3, 2e-3, 2e-3, 3e-3], [False, False, True, True])
    with pytest.raises(ValueError, match="separated by size"):  # POD falling with size
        fit_pod(a, [True, True, False, False])
    with pytest.raises(ValueError, match="slope"):  # overlapping but decreasing
        fit_pod(a, [True, False, True, False])


def test_invalid_input_raises():
    with pytest.raises(ValueError, match=r"\(0, inf\) m"):
        fit_pod([1e-3, 0.0, 2e-3], [True, False, True])
    with pytest.raises(ValueError, match=r"\(0, inf\) m"):
        fit_pod([1e-3, np.nan, 2e-3], [True, False, True])
    with pytest.raises(ValueError, match="shape"):
        fit_pod([1e-3, 2e-3], [True, False, True])
    with pytest.raises(ValueError, match="0/1"):
        fit_pod([1e-3, 2e-3, 3e-3], [0, 2, 1])
    with pytest.raises(ValueError, match="empty"):
        fit_pod([], [])
    fit = fit_pod(*_simulate("loglogistic", 200, seed=7))
    with pytest.raises(ValueError, match="confidence"):
        fit.size_bound(0.9, 1.0)


def test_insignificant_slope_gives_infinite_bound():
    # Barely overlapping data: the slope is not significant, the band never reaches 0.9.
    fit = fit_pod([1e-3, 2e-3, 3e-3, 4e-3], [False, True, False, True])
    assert fit.a90_95 == math.inf


@pytest.mark.slow
@pytest.mark.parametrize("name", LINKS)
def test_a90_95_coverage(name):
    true_a90 = math.exp(MU_TRUE + SIGMA_TRUE * (math.log(9.0) if name == "loglogistic"
                                                else stats.norm.ppf(0.9)))
    covered = [fit_pod(*_simulate(name, 300, seed=100 + r), link=LINKS[name]).a90_95 >= true_a90
               for r in range(400)]
    assert abs(np.mean(covered) - 0.95) < 0.04  # binomial sd ≈ 0.011 at 400 replications
