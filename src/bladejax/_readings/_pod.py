"""Probability of detection (POD) from hit/miss data, as in MIL-HDBK-1823A (MODEL.md §7).

A crack of size a (m) is detected with probability

    POD(a) = F((ln a − μ)/σ) = F(β0 + β1·ln a),   β1 = 1/σ,  β0 = −μ/σ,

where F is the link's cumulative distribution: the logistic function for the log-logistic ("logit")
model, the standard normal Φ for the log-normal ("probit") model. Both are offered as final
subclasses of `AbstractPODLink`. The fit is by maximum likelihood of the binomial hit/miss data,
with Newton–Raphson on (β0, β1) using the analytic gradient and Hessian; the covariance of the
estimate is the inverse of the observed information. Everything here runs on the host in numpy
(float64), independently of jax's precision setting: a POD fit is post-processing of a study.

Confidence bounds (MIL-HDBK-1823A §G, the Wald method): the linear predictor η(x) = β0 + β1·x,
x = ln a, has the delta-method variance Var η(x) = V00 + 2x·V01 + x²·V11 with V = Cov(β0, β1).
The one-sided lower (confidence) band is POD_L(a) = F(η(x) − z·√Var η(x)), z = Φ⁻¹(confidence);
a_p/conf (e.g. a90/95) is the size where that band reaches p, the root of a quadratic in x.

Data that leave the MLE undefined — all hits, all misses, or sizes that separate hits from misses
(every miss no larger than every hit, or the reverse) — raise `ValueError`; so does a fit whose
slope is not positive (POD falling with size). Newton failing to converge raises `RuntimeError`.
"""

import abc
import math
from statistics import NormalDist

import equinox as eqx
import numpy as np
from jaxtyping import ArrayLike

from .._config import register

_erfc = np.vectorize(math.erfc, otypes=[float])
_LOG_SQRT_2PI = 0.5 * math.log(2.0 * math.pi)


def _normal_logcdf(z):
    """log Φ(z), accurate in both tails (erfc for z ≥ −30, asymptotic series below)."""
    z = np.asarray(z, dtype=float)
    out = np.empty_like(z)
    far = z < -30.0
    near = ~far
    out[near] = np.log(0.5 * _erfc(-z[near] / math.sqrt(2.0)))
    if np.any(far):
        zf = z[far]
        # Φ(z) = φ(z)/(−z) · Σ_k (−1)^k (2k−1)!!/z^{2k}; the terms are < 1e-17 by k = 8 at z = −30.
        series = np.ones_like(zf)
        term = np.ones_like(zf)
        for k in range(1, 9):
            term = -term * (2 * k - 1) / zf**2
            series = series + term
        out[far] = -0.5 * zf**2 - _LOG_SQRT_2PI - np.log(-zf) + np.log(series)
    return out


class AbstractPODLink(eqx.Module):
    """The shape F of a POD curve in the standardised log size z = (ln a − μ)/σ (-).

    Subclasses give log F(z), log(1 − F(z)), log F′(z), d log F′/dz and F⁻¹(p), in numpy
    (float64). `LogLogisticLink` (logit, the default) and `LogNormalLink` (probit) are offered.
    """

    @abc.abstractmethod
    def log_cdf(self, z):
        """log F(z)."""
        raise NotImplementedError

    @abc.abstractmethod
    def log_sf(self, z):
        """log(1 − F(z))."""
        raise NotImplementedError

    @abc.abstractmethod
    def log_pdf(self, z):
        """log F′(z)."""
        raise NotImplementedError

    @abc.abstractmethod
    def dlog_pdf(self, z):
        """d/dz log F′(z) = F″(z)/F′(z)."""
        raise NotImplementedError

    @abc.abstractmethod
    def quantile(self, p: float) -> float:
        """F⁻¹(p) for 0 < p < 1."""
        raise NotImplementedError

    def cdf(self, z):
        """F(z), the POD at standardised log size z (-)."""
        return np.exp(self.log_cdf(z))


# Written by the names MIL-HDBK-1823A users know (a results file's pod_link attribute).
@register(name="log-logistic", aliases=("logit",))
class LogLogisticLink(AbstractPODLink):
    """Log-logistic POD (logit link): F(z) = 1/(1 + e^(−z)); a_p = exp(μ + σ·ln(p/(1−p)))."""

    def log_cdf(self, z):
        return -np.logaddexp(0.0, -np.asarray(z, dtype=float))

    def log_sf(self, z):
        return -np.logaddexp(0.0, np.asarray(z, dtype=float))

    def log_pdf(self, z):
        return self.log_cdf(z) + self.log_sf(z)

    def dlog_pdf(self, z):
        return 1.0 - 2.0 * self.cdf(z)

    def quantile(self, p: float) -> float:
        return math.log(p / (1.0 - p))


@register(name="log-normal", aliases=("probit",))
class LogNormalLink(AbstractPODLink):
    """Log-normal POD (probit link): F(z) = Φ(z); a_p = exp(μ + σ·Φ⁻¹(p))."""

    def log_cdf(self, z):
        return _normal_logcdf(z)

    def log_sf(self, z):
        return _normal_logcdf(-np.asarray(z, dtype=float))

    def log_pdf(self, z):
        return -0.5 * np.asarray(z, dtype=float) ** 2 - _LOG_SQRT_2PI

    def dlog_pdf(self, z):
        return -np.asarray(z, dtype=float)

    def quantile(self, p: float) -> float:
        return NormalDist().inv_cdf(p)


def _check_probability(name: str, p: float):
    if not (0.0 < p < 1.0):
        raise ValueError(f"{name} = {p!r} is out of range: allowed (0, 1).")


class PODFit(eqx.Module):
    """A maximum-likelihood POD curve POD(a) = F((ln a − μ)/σ), built by `fit_pod`.

    Sizes are in metres; μ is in ln(m), σ is dimensionless (a spread in ln a).

    **Fields**
    - `link`: the `AbstractPODLink` (F).
    - `mu` (ln m), `sigma` (-): location and scale of the POD curve in ln a.
    - `beta`: (β0, β1), intercept (-) and slope (-) of the linear predictor η = β0 + β1·ln a.
    - `beta_covariance`: 2×2 covariance of (β0, β1), inverse observed information.
    - `covariance`: 2×2 covariance of (μ, σ), by the delta method from `beta_covariance`.
    - `n_inspections`, `n_hits`: number of hit/miss observations and of hits.
    - `log_likelihood`: the maximised binomial log-likelihood.
    - `n_steps`: Newton iterations used.
    """

    link: AbstractPODLink
    mu: float
    sigma: float
    beta: np.ndarray
    beta_covariance: np.ndarray
    covariance: np.ndarray
    n_inspections: int
    n_hits: int
    log_likelihood: float
    n_steps: int

    @property
    def standard_errors(self) -> np.ndarray:
        """Standard errors of (μ, σ) (ln m, -)."""
        return np.sqrt(np.diag(self.covariance))

    def pod(self, a: ArrayLike) -> np.ndarray:
        """POD at crack sizes `a` (m), in [0, 1]."""
        x = np.log(np.asarray(a, dtype=float))
        return self.link.cdf(self.beta[0] + self.beta[1] * x)

    def pod_lower(self, a: ArrayLike, confidence: float = 0.95) -> np.ndarray:
        """One-sided lower confidence band of the POD at sizes `a` (m) (Wald, MIL-HDBK-1823A).

        **Arguments**
        - `a`: crack sizes (m), > 0.
        - `confidence`: one-sided confidence level, in (0, 1).

        **Returns** F(η(x) − z·√(V00 + 2x·V01 + x²·V11)) with x = ln a, z = Φ⁻¹(confidence).
        """
        _check_probability("confidence", confidence)
        z = NormalDist().inv_cdf(confidence)
        x = np.log(np.asarray(a, dtype=float))
        v = self.beta_covariance
        var = v[0, 0] + 2.0 * x * v[0, 1] + x**2 * v[1, 1]
        return self.link.cdf(self.beta[0] + self.beta[1] * x - z * np.sqrt(var))

    def size_at(self, p: float) -> float:
        """Crack size a_p (m) detected with probability `p`: exp(μ + σ·F⁻¹(p))."""
        _check_probability("p", p)
        return math.exp(self.mu + self.sigma * self.link.quantile(p))

    def size_bound(self, p: float, confidence: float = 0.95) -> float:
        """Upper one-sided confidence bound on a_p (m), e.g. a90/95 for p = 0.9, confidence 0.95.

        The size where the lower band `pod_lower` reaches `p` (MIL-HDBK-1823A, Wald method): the
        larger root x of (β0 + β1·x − q)² = z²·(V00 + 2x·V01 + x²·V11), q = F⁻¹(p),
        z = Φ⁻¹(confidence); returns exp(x). If the slope is not significant at that confidence
        (β1² ≤ z²·V11) the band never reaches `p` and the bound is `inf`.
        """
        _check_probability("p", p)
        _check_probability("confidence", confidence)
        q = self.link.quantile(p)
        z = NormalDist().inv_cdf(confidence)
        b0, b1 = (float(b) for b in self.beta)
        v = self.beta_covariance
        d = b0 - q
        qa = b1**2 - z**2 * v[1, 1]
        qb = b1 * d - z**2 * v[0, 1]  # half the linear coefficient
        qc = d**2 - z**2 * v[0, 0]
        if qa <= 0.0:
            return math.inf
        disc = qb**2 - qa * qc  # > 0: the quadratic is negative at x = x_p
        return math.exp((-qb + math.sqrt(max(disc, 0.0))) / qa)

    @property
    def a50(self) -> float:
        """Size detected half the time, exp(μ) (m)."""
        return self.size_at(0.5)

    @property
    def a90(self) -> float:
        """Size detected 90% of the time, exp(μ + σ·F⁻¹(0.9)) (m)."""
        return self.size_at(0.9)

    @property
    def a90_95(self) -> float:
        """Upper 95% one-sided confidence bound on a90 (m); see `size_bound`."""
        return self.size_bound(0.9, 0.95)


def _log_likelihood(link, eta, n, y):
    return float(np.sum(y * link.log_cdf(eta) + (n - y) * link.log_sf(eta)))


def _derivatives(link, eta, n, y):
    """dℓ/dη and d²ℓ/dη² per distinct size, from log-space ratios r1 = F′/F, r0 = F′/(1−F)."""
    lp = link.log_pdf(eta)
    r1 = np.exp(lp - link.log_cdf(eta))
    r0 = np.exp(lp - link.log_sf(eta))
    g = link.dlog_pdf(eta)
    d1 = y * r1 - (n - y) * r0
    d2 = y * (r1 * g - r1**2) - (n - y) * (r0 * g + r0**2)
    return d1, d2


def fit_pod(
    sizes: ArrayLike,
    hits: ArrayLike,
    *,
    link: AbstractPODLink = LogLogisticLink(),
    max_steps: int = 100,
    xtol: float = 1e-12,
) -> PODFit:
    """Fit a POD curve to hit/miss data by maximum likelihood (MIL-HDBK-1823A).

    **Arguments**
    - `sizes`: crack sizes a (m), > 0 and finite, any shape; repeated sizes are allowed (they
      are pooled into binomial counts).
    - `hits`: same shape, bool or 0/1: whether each inspection found its crack.
    - `link`: `LogLogisticLink()` (default, logit) or `LogNormalLink()` (probit).
    - `max_steps`: most Newton iterations.
    - `xtol`: convergence when every Newton step is below `xtol·(1 + |β|)`.

    **Returns** a `PODFit` with μ (ln m), σ (-), their covariance, `pod(a)`, `pod_lower(a)`,
    `a50`, `a90` and `a90_95` (m).

    **Raises** `ValueError` for invalid input or data without a finite MLE (all hits, all misses,
    hits separated from misses by size) or with a non-positive fitted slope; `RuntimeError` if
    Newton does not converge in `max_steps`.
    """
    if not isinstance(link, AbstractPODLink):
        raise ValueError(f"link = {link!r} must be an AbstractPODLink (LogLogisticLink or LogNormalLink).")
    a = np.asarray(sizes, dtype=float).ravel()
    h_raw = np.asarray(hits)
    if np.shape(sizes) != h_raw.shape:
        raise ValueError(f"sizes has shape {np.shape(sizes)} and hits {h_raw.shape}; they must match.")
    if a.size == 0:
        raise ValueError("sizes is empty: a POD fit needs hit/miss data.")
    if not np.all(np.isfinite(a)) or np.any(a <= 0):
        bad = a[~(np.isfinite(a) & (a > 0))][0]
        raise ValueError(f"sizes contains {bad!r} m: allowed finite sizes in (0, inf) m.")
    h = h_raw.ravel().astype(float)
    if not np.all((h == 0) | (h == 1)):
        raise ValueError("hits must be bool or 0/1.")
    hit = h == 1
    n_hits = int(hit.sum())
    if n_hits == 0 or n_hits == a.size:
        which = "misses" if n_hits == 0 else "hits"
        raise ValueError(f"all {a.size} inspections are {which}: the POD curve is not identifiable.")
    x_all = np.log(a)
    min_hit, max_hit = x_all[hit].min(), x_all[hit].max()
    min_miss, max_miss = x_all[~hit].min(), x_all[~hit].max()
    if max_miss <= min_hit:
        raise ValueError(
            f"hits and misses are separated by size (largest miss {math.exp(max_miss):.6g} m <= "
            f"smallest hit {math.exp(min_hit):.6g} m): the maximum-likelihood slope is infinite. "
            "Add inspections in the overlap region."
        )
    if max_hit <= min_miss:
        raise ValueError(
            f"hits and misses are separated by size with every hit ({math.exp(max_hit):.6g} m or "
            f"less) no larger than every miss: POD would fall with size."
        )

    # Pool repeated sizes into binomial counts; centre x for a well-conditioned Newton.
    x, inverse = np.unique(x_all, return_inverse=True)
    n = np.bincount(inverse).astype(float)
    y = np.bincount(inverse, weights=h)
    xc = x.mean()
    u = x - xc
    design = np.stack([np.ones_like(u), u], axis=-1)

    theta = np.array([link.quantile(n_hits / a.size), 0.0])  # (γ0, β1) with η = γ0 + β1·u
    ll = _log_likelihood(link, design @ theta, n, y)
    for step in range(1, max_steps + 1):
        d1, d2 = _derivatives(link, design @ theta, n, y)
        grad = design.T @ d1
        hess = (design * d2[:, None]).T @ design
        delta = -np.linalg.solve(hess, grad)
        t = 1.0
        for _ in range(60):  # step halving: the log-likelihood is concave, so this terminates
            trial = theta + t * delta
            ll_trial = _log_likelihood(link, design @ trial, n, y)
            if ll_trial >= ll - 1e-12 * abs(ll):
                break
            t *= 0.5
        theta, ll = trial, ll_trial
        if np.all(np.abs(t * delta) <= xtol * (1.0 + np.abs(theta))):
            break
    else:
        raise RuntimeError(f"fit_pod: Newton did not converge in max_steps = {max_steps} steps.")

    d1, d2 = _derivatives(link, design @ theta, n, y)
    info = -(design * d2[:, None]).T @ design
    cov_centred = np.linalg.inv(info)
    gamma0, b1 = theta
    if not b1 > 0:
        raise ValueError(f"fitted slope β1 = {b1:.6g} <= 0: POD does not increase with crack size.")
    # β0 = γ0 − β1·x̄: (β0, β1) = T·(γ0, β1).
    tmat = np.array([[1.0, -xc], [0.0, 1.0]])
    beta = tmat @ theta
    beta_cov = tmat @ cov_centred @ tmat.T
    b0 = beta[0]
    mu, sigma = -b0 / b1, 1.0 / b1
    jac = np.array([[-1.0 / b1, b0 / b1**2], [0.0, -1.0 / b1**2]])  # ∂(μ, σ)/∂(β0, β1)
    return PODFit(
        link=link,
        mu=float(mu),
        sigma=float(sigma),
        beta=beta,
        beta_covariance=beta_cov,
        covariance=jac @ beta_cov @ jac.T,
        n_inspections=int(a.size),
        n_hits=n_hits,
        log_likelihood=float(ll),
        n_steps=step,
    )
