"""Identification: the blade mistuning from a baseline reading, and which blade is cracked, how
much stiffness it lost and where the crack may be, from a baseline and a current reading
(issue 27; MODEL.md §2–3, §7).

**Model.** A `CrackSurrogate` (`_surrogate.py`): the features of a disk with stiffness factors
δk (N,) and a crack of flexibility ΔC in blade j are y = roll_j(c(ΔC) + J(ΔC)·roll_{−j} δk),
linear in δk at each ΔC. A reading is y plus noise: the sensor's (`feature_noise`) and the
surrogate's own error (`CrackSurrogate.model_std`), independent Gaussians per feature.

**Inference.** The prior: δk ~ Normal(0, σ² I), σ the disk's `mistuning_std`; "no crack" with
probability `prior_no_crack`; otherwise a blade uniform over the N, a depth uniform in
`depth_range` and a location uniform in `location_range` (a box). Because the model is
linear in δk at fixed (j, ΔC), δk is integrated out exactly (a Gaussian marginal: the
Gauss–Newton normal equations of the stacked baseline and current readings, with the prior as
Tikhonov term), so the likelihood of every hypothesis (j, a, l_c) is exact: no Laplace
approximation at the ΔC = 0 boundary, where it fails. Depth and location enter only through
ΔC = c_θ(a)·l_c², so the likelihood is evaluated on a line of ΔC (coarse, then fine where it
is not negligible), the box's prior enters as the prior mass of ΔC along that line (exact up
to quadrature), and the posterior over depth × location is constant along curves of equal
ΔC; `CrackIdentification` reports the stiffness loss as the identified quantity, and depth and
location as marginal intervals over that band (wide where the data cannot separate them), with
the misfit over the grid as a figure.

`identify_mistuning` is the same linear-Gaussian model on the baseline alone (the intact disk,
ΔC = 0): δk's posterior mean and covariance (Fisher information plus the prior).
"""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._model._beam import rotating_stiffness
from .._model._disk import Disk
from .._solvers._features import N_HARMONICS, Features
from .._readings._sensors import AbstractSensor, ExactSensor, TipTiming, WhiteNoise
from .._engine._solve import Result
from ._surrogate import (DEFAULT_DEPTH_FRACTION, FEATURES, CrackSurrogate, flexibility,
                         full_covariance_seeds)
from .._validate import instance, integer, real

DEFAULT_FEATURES = ("1x",)
#: How `identify_crack` models the surrogate's error in the two readings (`_likelihoods`).
MODEL_ERRORS = ("independent", "pairwise", "full")


class Reading(eqx.Module):
    """One reading of a disk: per blade trunk, the amplitude (N,) and the harmonics 1x … 5x
    (N, 5) (m), and the sensor that read them. Build it with `reading(...)`."""

    amplitude: np.ndarray
    harmonics: np.ndarray
    sensor: AbstractSensor = eqx.field(static=True)

    def values(self) -> np.ndarray:
        """(6, N): the amplitude and 1x … 5x, in the order of `FEATURES`."""
        return np.concatenate([self.amplitude[None], self.harmonics.T])


def reading(label: str, value, disk: Disk, sensor: AbstractSensor | None = None) -> Reading:
    """A `Reading` from a `Result` (of `simulate`: the exact sensor), a `Features` (of one
    disk), a `Reading`, a dict with "amplitude" (N,) and "harmonics" (N, 5), or a tuple
    (amplitude, harmonics): metres. `sensor` is the sensor of plain arrays (None: exact); a
    `Result` or `Features` was read by the exact sensor. The shapes must fit the disk's N
    blades; NaN is allowed only where the sensor cannot see (tip timing above its harmonics)."""
    own = None
    if isinstance(value, Result):
        value, own = value.features, ExactSensor()
    if isinstance(value, Reading):
        amp, harm, own = value.amplitude, value.harmonics, value.sensor
    elif isinstance(value, Features):
        amp, harm, own = value.amplitude, value.harmonics, own or ExactSensor()
    elif isinstance(value, dict):
        unknown = set(value) - {"amplitude", "harmonics"}
        if unknown or "harmonics" not in value:
            raise ValueError(f"{label}: a dict reading needs the keys 'amplitude' (N,) and "
                             f"'harmonics' (N, 5); got {sorted(value)}.")
        amp, harm = value.get("amplitude"), value["harmonics"]
    elif isinstance(value, (tuple, list)) and len(value) == 2:
        amp, harm = value
    else:
        raise TypeError(f"{label} = {value!r} ({type(value).__name__}) has the wrong type: "
                        "allowed a bladejax Result, Features or Reading, a dict with "
                        "'amplitude' and 'harmonics', or a tuple (amplitude (N,), harmonics "
                        "(N, 5)) in m.")
    if sensor is not None:
        instance("sensor", sensor, AbstractSensor,
                 "None or a sensor (ExactSensor, WhiteNoise, TipTiming)")
        if own is not None and own != sensor:
            raise ValueError(f"{label} was read by {own.label!r}, but sensor = "
                             f"{sensor.label!r}: give one sensor.")
    sensor = own or sensor or ExactSensor()
    n = disk.n_blades
    harm = _array(f"{label} harmonics", harm, (n, N_HARMONICS), n)
    amp = (np.full(n, np.nan) if amp is None else _array(f"{label} amplitude", amp, (n,), n))
    seen = _seen(sensor)
    for name, arr, ok in ((f"{label} amplitude", amp, None), (f"{label} harmonics", harm, seen)):
        finite = np.isfinite(arr)
        must = np.ones(arr.shape, bool) if ok is None else np.broadcast_to(ok, arr.shape)
        if name.endswith("amplitude") and np.all(np.isnan(amp)):
            must = np.zeros(arr.shape, bool)  # not given
        bad = must & ~finite
        if np.any(bad):
            idx = tuple(int(i) for i in np.argwhere(bad)[0])
            raise ValueError(f"{name}{list(idx)} = {float(arr[idx])!r} must be finite (got NaN or "
                             f"inf): allowed finite amplitudes >= 0 m (NaN only where "
                             f"{sensor.label!r} cannot see).")
        neg = finite & (arr < 0)
        if np.any(neg):
            idx = tuple(int(i) for i in np.argwhere(neg)[0])
            raise ValueError(f"{name}{list(idx)} = {float(arr[idx])!r} m is out of range: allowed "
                             "amplitudes >= 0 m (an amplitude is a magnitude).")
    return Reading(amplitude=amp, harmonics=harm, sensor=sensor)


def _array(label, value, shape, n):
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise TypeError(f"{label} = {value!r} ({type(value).__name__}) has the wrong type: "
                        f"allowed a real array of shape {shape} (m).") from None
    if arr.shape != shape:
        extra = (f" (the disk has N = {n} blades; the reading has "
                 f"{arr.shape[0] if arr.ndim else 0})" if arr.ndim and arr.shape[0] != n
                 else "")
        raise ValueError(f"{label} has shape {arr.shape}: allowed {shape} (m){extra}.")
    return arr


def _seen(sensor) -> np.ndarray:
    """(5,) bool: the harmonics 1x … 5x the sensor measures."""
    if isinstance(sensor, TipTiming):
        return np.arange(1, N_HARMONICS + 1) <= sensor.n_harmonics
    return np.ones(N_HARMONICS, bool)


def feature_noise(sensor: AbstractSensor, disk: Disk, options) -> np.ndarray:
    """(6,) the standard deviation (m) of each feature of `FEATURES` that the sensor's noise
    causes, per blade; NaN where it is not modelled (the amplitude of a noisy sensor: the max of
    a noisy window is biased by the noise's extremes) or not measured.

    White noise of std σ on n = window_periods × samples_per_period samples: each of the real
    and imaginary parts of a harmonic's single-sided coefficient has std σ·√(2/n), and so has
    the amplitude of a harmonic well above it. Tip timing: the least-squares covariance
    σ²·(XᵀX)⁻¹ of the design of the passages (probes × revolutions), half the trace of the
    harmonic's 2 × 2 block (the same for every blade: its phases are a shift of blade 0's).
    """
    out = np.full(len(FEATURES), np.nan)
    if isinstance(sensor, ExactSensor):
        return np.zeros(len(FEATURES))
    if isinstance(sensor, WhiteNoise):
        n = options.window_periods * options.samples_per_period
        out[1:] = sensor.std * math.sqrt(2.0 / n)
        return out
    if isinstance(sensor, TipTiming):
        e0 = disk.engine_order
        revolutions = options.window_periods // e0
        psi = e0 * np.asarray(sensor.probe_angles, float)
        h = np.arange(1, sensor.n_harmonics + 1)
        x = np.concatenate([np.ones((psi.size, 1)), np.stack(
            [np.cos(np.outer(psi, h)), np.sin(np.outer(psi, h))], axis=-1).reshape(psi.size, -1)],
            axis=1)
        cov = np.linalg.pinv(revolutions * x.T @ x)
        for k in range(sensor.n_harmonics):
            block = cov[1 + 2 * k: 3 + 2 * k, 1 + 2 * k: 3 + 2 * k]
            out[1 + k] = sensor.std * math.sqrt(0.5 * np.trace(block))
        return out
    raise TypeError(f"sensor = {sensor!r}: its noise is not modelled: allowed ExactSensor, "
                    "WhiteNoise or TipTiming.")


def _check_features(features, sensor, disk, options):
    if isinstance(features, str):
        features = (features,)
    features = tuple(features)
    if not features or any(f not in FEATURES for f in features) or len(set(features)) != len(
            features):
        raise ValueError(f"features = {features!r}: allowed a non-empty tuple of distinct "
                         f"names from {FEATURES}.")
    noise = feature_noise(sensor, disk, options)
    idx = np.array([FEATURES.index(f) for f in features])
    if np.any(np.isnan(noise[idx])):
        bad = [f for f, s in zip(features, noise[idx]) if np.isnan(s)]
        raise ValueError(f"features = {features!r}: {bad} cannot be used with "
                         f"{sensor.label!r} (not measured, or its noise not modelled: the "
                         "amplitude only with the exact sensor).")
    return idx, noise[idx]


def _readings(disk, surrogate, baseline, current, sensor, features):
    instance("disk", disk, Disk, "a bladejax.Disk")
    instance("surrogate", surrogate, CrackSurrogate, "a bladejax.CrackSurrogate "
             "(bladejax.crack_surrogate)")
    if surrogate.n_blades != disk.n_blades:
        raise ValueError(f"surrogate has N = {surrogate.n_blades} blades, the disk "
                         f"N = {disk.n_blades}: allowed a surrogate fitted to this disk.")
    base = reading("baseline", baseline, disk, sensor)
    cur = None if current is None else reading("current", current, disk, sensor)
    if cur is not None and cur.sensor != base.sensor:
        raise ValueError(f"baseline was read by {base.sensor.label!r} and current by "
                         f"{cur.sensor.label!r}: allowed readings of one sensor (their noise "
                         "and bias differ, so their difference would be read as a crack).")
    idx, noise = _check_features(features, base.sensor, disk, surrogate.options)
    if 0 in idx and any(np.all(np.isnan(r.amplitude)) for r in (base, cur) if r is not None):
        raise ValueError("features include 'amplitude', but a reading has none: allowed "
                         "features of the readings given.")
    return base, cur, idx, noise


class MistuningIdentification(eqx.Module):
    """The blade stiffness deviations δk (-) that reproduce a baseline reading
    (`identify_mistuning`): `deviation` (N,) the posterior mean, `covariance` (N, N) and
    `std` (N,) its uncertainty (inverse of the Fisher information plus the prior's);
    `fisher` (N, N) the Fisher information of the reading alone (1/-²); `stiffness` (N,) the
    blade stiffnesses k_r·(1 + δk) (N/m); `chi2` the misfit of the fit and `n_data` the
    number of features it used."""

    deviation: np.ndarray
    covariance: np.ndarray
    std: np.ndarray
    fisher: np.ndarray
    stiffness: np.ndarray
    chi2: float
    n_data: int


def identify_mistuning(disk: Disk, baseline, *, surrogate: CrackSurrogate, sensor=None,
                       features=DEFAULT_FEATURES, mistuning_std: float | None = None
                       ) -> MistuningIdentification:
    """The blade stiffness deviations δk, with their covariance, that reproduce the baseline.

    The model (the surrogate at ΔC = 0: its first node, c + J·δk) is linear in δk, so
    Gauss–Newton converges in one step, with J the fitted Jacobian itself:
    δk = (JᵀR⁻¹J + σ⁻²I)⁻¹·JᵀR⁻¹·(y − c), covariance the inverse of that matrix (the Fisher
    information JᵀR⁻¹J plus the prior's σ⁻²I).

    **Arguments:** `disk`; `baseline` a reading (see `reading`); `surrogate` a
    `CrackSurrogate` of this disk; `sensor` the sensor of plain arrays (None: exact);
    `features` the names used (default 1x); `mistuning_std` the prior's σ (-), default
    the disk's.
    """
    base, _, idx, noise = _readings(disk, surrogate, baseline, None, sensor, features)
    sigma = float(disk.mistuning_std) if mistuning_std is None else mistuning_std
    real("mistuning_std", sigma, low=0.0, low_open=True)
    c, jac, std = (np.asarray(a) for a in _at_zero(surrogate))
    j = jac[idx].reshape(-1, disk.n_blades)
    var = (noise[:, None] ** 2 + std[idx] ** 2).ravel()
    y = base.values()[idx].ravel()
    resid = y - c[idx].ravel()
    fisher = j.T @ (j / var[:, None])
    cov = np.linalg.inv(fisher + np.eye(disk.n_blades) / sigma**2)
    dk = cov @ (j.T @ (resid / var))
    chi2 = float(np.sum((resid - j @ dk) ** 2 / var))
    return MistuningIdentification(
        deviation=dk, covariance=cov, std=np.sqrt(np.diag(cov)), fisher=fisher,
        stiffness=float(rotating_stiffness(disk)) * (1.0 + dk), chi2=chi2, n_data=int(y.size))


@eqx.filter_jit
def _at_zero(surrogate):
    return surrogate.at(0.0)


def _log_marginal(r, b, logdet_r, sigma):
    """log Normal(z; mean, σ²·B·Bᵀ + R) (δk integrated out) by Woodbury, from the whitened
    residual r = L⁻¹(z − mean), whitened B = L⁻¹B (R = L·Lᵀ) and log det R."""
    a = jnp.eye(b.shape[1]) / sigma**2 + b.T @ b
    chol = jnp.linalg.cholesky(a)
    v = jax.scipy.linalg.solve_triangular(chol, b.T @ r, lower=True)
    quad = r @ r - v @ v
    logdet = 2.0 * jnp.sum(jnp.log(jnp.diag(chol))) + b.shape[1] * jnp.log(sigma**2) + logdet_r
    return -0.5 * (quad + logdet + r.size * jnp.log(2.0 * jnp.pi))


@eqx.filter_jit
def _likelihoods(surrogate, idx, noise, z, sigma, blades, dcs, model_error):
    """log p(z | blade, ΔC), shape (ΔC, blade), for every ΔC of `dcs` and blade of `blades`,
    δk integrated out; `idx` a tuple of feature indices (static). The noise of the readings is
    the sensor's (independent) plus the surrogate's error (`MODEL_ERRORS`):

    - "independent": independent for every feature, blade and reading;
    - "pairwise": correlated between the baseline and the current reading of one feature and
      blade (`model_corr`), every pair whitened by its own 2 × 2 Cholesky factor;
    - "full": the fit's covariance across features, blades and both readings
      (`CrackSurrogate.covariance`), one Cholesky factor per ΔC. The readings are turned to
      the candidate blade instead of the model (y = roll_j(c + J·roll_{-j}(δk)), so
      roll_{-j}(y) = c + J·δk' with δk' as likely as δk), so one factor serves every blade.
    """
    idx = np.asarray(idx)
    c0, j0, s0 = surrogate.at(0.0)
    c0, j0, s0 = c0[idx], j0[idx], s0[idx]
    n = c0.shape[-1]
    nz = jnp.asarray(noise)[:, None] ** 2
    zb, zc = z[: c0.size].reshape(c0.shape), z[c0.size:].reshape(c0.shape)

    if model_error == "full":
        sensor = jnp.concatenate([jnp.broadcast_to(nz, c0.shape).ravel()] * 2)

        def at_full(dc):
            c, j, _ = surrogate.at(dc)
            cov = surrogate.covariance(dc, tuple(int(i) for i in idx))
            chol = jnp.linalg.cholesky(cov + jnp.diag(sensor))
            b = jnp.concatenate([j0.reshape(-1, n), j[idx].reshape(-1, n)])
            return c[idx], chol, jax.scipy.linalg.solve_triangular(chol, b, lower=True)

        def one_full(blade, c, chol, b):
            yb, yc = jnp.roll(zb, -blade, axis=-1), jnp.roll(zc, -blade, axis=-1)
            r = jax.scipy.linalg.solve_triangular(
                chol, jnp.concatenate([(yb - c0).ravel(), (yc - c).ravel()]), lower=True)
            logdet = 2.0 * jnp.sum(jnp.log(jnp.diag(chol)))
            return _log_marginal(r, b, logdet, sigma)

        c, chol, b = jax.vmap(at_full)(jnp.asarray(dcs))
        return jax.vmap(jax.vmap(one_full, in_axes=(0, None, None, None)),
                        in_axes=(None, 0, 0, 0))(jnp.asarray(blades), c, chol, b)

    def at(dc):  # the surrogate at ΔC once, for every blade
        c, j, s = surrogate.at(dc)
        rho = surrogate.correlation(dc) if model_error == "pairwise" else jnp.zeros_like(s)
        return c[idx], j[idx], s[idx], rho[idx]

    def one(blade, c, j, s, rho):
        perm = (jnp.arange(n) - blade) % n  # roll_j on the blade axis: y_i = y'_{i-j}
        c, s, rho = c[:, perm], s[:, perm], rho[:, perm]
        j = j[:, perm][:, :, perm]  # roll_j ∘ J ∘ roll_{-j}
        l11 = jnp.sqrt(s0**2 + nz)
        l21 = rho * s0 * s / l11
        l22 = jnp.sqrt(s**2 + nz - l21**2)
        w1 = (zb - c0) / l11
        w2 = (zc - c - l21 * w1) / l22
        b1 = j0 / l11[..., None]
        b2 = (j - l21[..., None] * b1) / l22[..., None]
        r = jnp.concatenate([w1.ravel(), w2.ravel()])
        b = jnp.concatenate([b1.reshape(-1, n), b2.reshape(-1, n)])
        logdet = 2.0 * (jnp.sum(jnp.log(l11)) + jnp.sum(jnp.log(l22)))
        return _log_marginal(r, b, logdet, sigma)

    c, j, s, rho = jax.vmap(at)(jnp.asarray(dcs))
    return jax.vmap(jax.vmap(one, in_axes=(0, None, None, None, None)),
                    in_axes=(None, 0, 0, 0, 0))(jnp.asarray(blades), c, j, s, rho)


class CrackIdentification(eqx.Module):
    """What `identify_crack` found (all numpy; lengths in m).

    - `verdict`: the most probable hypothesis, a blade 0 … N−1 or −1 for "no crack";
      `blade_probability` (N,) and `no_crack_probability`: the posterior of the N + 1
      hypotheses (they sum to 1).
    - Given a crack (the posterior conditional on one, over every blade):
      `stiffness_loss` (median, 5 %, 95 %) of 1 − k_c/k_j (-), `flexibility` the same of ΔC
      (m/N), `depth` and `location` the same of a and l_c (m): marginals over the grid, wide
      where the data cannot separate depth from location.
    - `map_blade`: the most probable blade if there is a crack (= `verdict` unless that is −1).
    - `depths` (n_a,), `locations` (n_l,): the grid; `posterior` (n_a, n_l): the posterior
      mass of its cells given a crack in `map_blade` (sums to 1);
      `misfit` (n_a, n_l): −2 log-likelihood relative to its minimum over the grid, same blade.
    - `mistuning`: the `MistuningIdentification` of the baseline.
    - `log_likelihood_no_crack`, `log_likelihood` (N, n_a, n_l): for diagnosis.
    """

    verdict: int
    blade_probability: np.ndarray
    no_crack_probability: float
    stiffness_loss: tuple
    flexibility: tuple
    depth: tuple
    location: tuple
    depths: np.ndarray
    locations: np.ndarray
    posterior: np.ndarray
    misfit: np.ndarray
    map_blade: int
    mistuning: MistuningIdentification
    log_likelihood_no_crack: float
    log_likelihood: np.ndarray
    _disk: Disk

    def summary(self) -> str:
        """The verdict with its uncertainty, in words (mm, %)."""
        p = self.blade_probability
        lines = []
        if self.verdict < 0:
            lines.append(f"verdict: no crack (probability {self.no_crack_probability:.3f}); "
                         f"most probable blade if cracked: {self.map_blade} "
                         f"(probability {p[self.map_blade]:.3f})")
        else:
            lines.append(f"verdict: crack in blade {self.verdict} (probability "
                         f"{p[self.verdict]:.3f}; no crack {self.no_crack_probability:.3f})")
        order = np.argsort(p)[::-1][:3]
        lines.append("blade probabilities (top 3): " + ", ".join(
            f"{int(i)}: {p[i]:.3f}" for i in order))

        def lo_hi(t, s, u):
            return f"{t[0] * s:.3g} {u} (90 %: {t[1] * s:.3g} … {t[2] * s:.3g})"

        lines.append("given a crack: stiffness loss " + lo_hi(self.stiffness_loss, 100, "%"))
        lines.append("               flexibility ΔC " + lo_hi(self.flexibility, 1e6, "um/N"))
        lines.append("               depth " + lo_hi(self.depth, 1e3, "mm")
                     + ", location from tip " + lo_hi(self.location, 1e3, "mm"))
        lines.append("               (depth and location trade off along curves of equal ΔC: "
                     "see the misfit figure)")
        return "\n".join(lines)

    def figure(self, truth=None) -> "Figure":
        """The misfit over depth × location given a crack in `map_blade`, with the curves of
        the median ΔC and of its 90 % interval (a `matplotlib.figure.Figure`, no
        pyplot). `truth` = (depth, location) in m is marked if given."""
        from .._io._plots import _figure

        fig = _figure(figsize=(5.4, 4.0))
        ax = fig.subplots()
        a_mm, l_mm = self.depths * 1e3, self.locations * 1e3
        show = np.clip(self.misfit, 0.0, 50.0)
        mesh = ax.pcolormesh(l_mm, a_mm, show, shading="nearest", cmap="viridis_r")
        fig.colorbar(mesh, ax=ax, label="misfit −2 Δlog L (clipped at 50)")
        # the band of ΔC inside the 90 % interval, on a fine grid: a curve of equal ΔC is
        # what the data determine (the grid's cells are coarser than the band)
        fa = np.linspace(self.depths[0], self.depths[-1], 200)
        fl = np.linspace(self.locations[0], self.locations[-1], 200)
        fine = flexibility(self._disk, fa[:, None], fl[None, :])
        levels = sorted({self.flexibility[1], self.flexibility[0], self.flexibility[2]})
        if fine.min() < levels[-1] and levels[0] < fine.max() and levels[0] < levels[-1]:
            ax.contour(fl * 1e3, fa * 1e3, fine, levels=levels, colors="w",
                       linestyles=["--", "-", "--"][:len(levels)], linewidths=1.0)
        ax.plot([], [], "w-", label="median ΔC (--: 90 % interval)")
        if truth is not None:
            ax.plot(truth[1] * 1e3, truth[0] * 1e3, "r*", ms=10, label="truth")
        ax.set_xlabel("crack distance from tip l_c (mm)")
        ax.set_ylabel("crack depth a (mm)")
        ax.set_title(f"blade {self.map_blade}: P = {self.blade_probability[self.map_blade]:.2f}"
                     f", no crack {self.no_crack_probability:.2f}", fontsize=9)
        ax.legend(fontsize=7, loc="upper right")
        return fig


#: Points of each of the two lines of ΔC the likelihood is evaluated on (`identify_crack`).
LINE_POINTS = 256
#: The fine line spans the ΔC where the coarse line's log-likelihood is within this of its
#: maximum (e^-40: nothing beyond it can carry posterior mass).
LINE_SPAN = 40.0
#: Cells per axis of the depth × location grid the marginal intervals are taken on.
MARGINAL_POINTS = 256


def _midpoints(lo, hi, n):
    """The midpoints of `n` equal cells of [lo, hi]."""
    return lo + (np.arange(n) + 0.5) / n * (hi - lo)


def _flexibility_prior(disk, edges, depth_range, location_range, n=500):
    """P(ΔC ≤ x) at each x of `edges` (m/N) for a crack uniform over the box depth_range ×
    location_range (m, depth_range[0] < depth_range[1]): ΔC = c_θ(a)·l_c² with c_θ rising in
    a, so for each of `n` locations (midpoints) the share of depths with c_θ(a) ≤ x / l_c², by
    interpolation of c_θ on `n` depths; averaged over the locations."""
    d_lo, d_hi = depth_range
    a = np.linspace(d_lo, d_hi, n)
    c = flexibility(disk, a, 1.0)  # c_θ(a) (m/N at l_c = 1 m)
    y = np.asarray(edges)[None, :] / _midpoints(*location_range, n)[:, None] ** 2
    depth = np.interp(y, c, a)  # the depth at which c_θ reaches y (clipped to the box)
    return np.mean((depth - d_lo) / (d_hi - d_lo), axis=0)


def _cell_quantiles(centres, mass, qs=(0.5, 0.05, 0.95)):
    """Quantiles of a density uniform within each grid cell (cells of equal width centred on
    `centres`, masses `mass`): the CDF is piecewise linear between the cells' edges."""
    step = centres[1] - centres[0]
    edges = np.concatenate([centres - 0.5 * step, centres[-1:] + 0.5 * step])
    cdf = np.concatenate([[0.0], np.cumsum(mass)])
    cdf = cdf / cdf[-1]
    return tuple(float(np.interp(q, cdf, edges)) for q in qs)


def _quantiles(values, weights, qs=(0.5, 0.05, 0.95)):
    order = np.argsort(values)
    v, w = values[order], weights[order]
    cum = np.cumsum(w)
    cum = cum / cum[-1]
    return tuple(float(np.interp(q, cum - 0.5 * w / w.sum(), v)) for q in qs)


def identify_crack(disk: Disk, baseline, current, *, surrogate: CrackSurrogate, sensor=None,
                   features=DEFAULT_FEATURES, prior_no_crack: float = 0.5,
                   depth_range=None, location_range=None, grid: tuple = (40, 40),
                   mistuning_std: float | None = None,
                   model_error: str = "full") -> CrackIdentification:
    """Which blade is cracked (or none), how much stiffness it lost, and where the crack may be,
    from a baseline reading of the healthy disk and a current one (module docstring).

    **Arguments:**

    - `disk`: the Disk (N blades; its `mistuning_std` is the prior's σ of the unknown
      mistuning unless `mistuning_std` is given).
    - `baseline`, `current`: readings of one sensor (see `reading`): a `Result`, `Features`,
      `Reading`, dict or (amplitude (N,), harmonics (N, 5)) in m.
    - `surrogate`: a `CrackSurrogate` of this disk (`crack_surrogate`, the one-time precompute),
      fitted with the SolveOptions (window) the readings were taken with.
    - `sensor`: the sensor of plain arrays (None: exact).
    - `features`: the names of `FEATURES` used, default ("1x",): the 2x of the cracked blade is
      off the surrogate by up to 20 of its stated errors (its interpolation in ΔC near the
      healthy 2x floor), which makes the intervals overconfident (docs/identification.md).
    - `prior_no_crack`: prior probability of no crack, in (0, 1).
    - `depth_range` (m), `location_range` (m): the prior box, default (0, 0.6·H] and
      [0.1·L, L]; every crack in it must be within the surrogate's ΔC range.
    - `grid`: (depth points, location points) of the reported misfit and posterior (the
      figure), each 2 … 400. The probabilities and intervals do not depend on it: they come
      from the likelihood on a line of ΔC and the box's prior mass along it.
    - `model_error`: how the surrogate's error enters, in the two readings of one disk
      (`MODEL_ERRORS`): "full" (default), its covariance across features, blades and both
      readings as its fit measured (`CrackSurrogate.covariance`; needs a surrogate of at least
      `full_covariance_seeds` seeds, the `crack_surrogate` default); "independent" for every
      feature, blade and reading; "pairwise", correlated between the readings of one feature
      and blade only. On 200 solved disks (STUDIES.md §2, a surrogate of the defaults) "full"
      named the right blade of 97 / 88.5 / 81 % (exact / white noise / tip timing) against
      87.5 / 86.5 / 80.5 % independent, and its 90 % ΔC intervals held 84.5 / 90.5 / 90 % of
      the truths against 99 / 97.5 / 87.5 % (independent: too wide) and 56 / 85.5 / 87 %
      (pairwise: too narrow).

    **Returns:** a `CrackIdentification`.
    """
    if current is None:
        raise TypeError("current = None: allowed a reading (identify_mistuning takes the "
                        "baseline alone).")
    base, cur, idx, noise = _readings(disk, surrogate, baseline, current, sensor, features)
    real("prior_no_crack", prior_no_crack, low=0.0, high=1.0, low_open=True, high_open=True)
    if model_error not in MODEL_ERRORS:
        raise ValueError(f"model_error = {model_error!r}: allowed one of {MODEL_ERRORS}.")
    needed = full_covariance_seeds(disk.n_blades, len(idx))
    if model_error == "full" and surrogate.n_seeds < needed:
        raise ValueError(
            f"model_error = 'full' with {len(idx)} feature(s) of {disk.n_blades} blades needs "
            f"a surrogate of at least {needed} seeds (its error covariance across blades and "
            f"readings is estimated from them); this one has {surrogate.n_seeds}: allowed "
            f"crack_surrogate(n_seeds >= {needed}), or model_error = 'independent'.")
    sigma = float(disk.mistuning_std) if mistuning_std is None else mistuning_std
    real("mistuning_std", sigma, low=0.0, low_open=True)
    h, length = float(disk.thickness), float(disk.length)
    d_lo, d_hi = (0.0, DEFAULT_DEPTH_FRACTION * h) if depth_range is None else depth_range
    l_lo, l_hi = (0.1 * length, length) if location_range is None else location_range
    real("depth_range[0]", d_lo, "m", low=0.0, high=h, high_open=True)
    real("depth_range[1]", d_hi, "m", low=d_lo, high=h, low_open=True, high_open=True)
    real("location_range[0]", l_lo, "m", low=0.0, high=length)
    real("location_range[1]", l_hi, "m", low=l_lo, high=length)
    if not (isinstance(grid, tuple) and len(grid) == 2):
        raise TypeError(f"grid = {grid!r}: allowed a tuple (depth points, location points).")
    for name, g in zip(("grid[0]", "grid[1]"), grid):
        integer(name, g, low=2, high=400)
    na, nl = grid
    # cell midpoints of the reported grid (the misfit figure, `posterior`)
    depths, locations = _midpoints(d_lo, d_hi, na), _midpoints(l_lo, l_hi, nl)
    dc = flexibility(disk, depths[:, None], locations[None, :])  # (na, nl)
    dc_max = float(flexibility(disk, d_hi, l_hi))  # ΔC rises with depth and location
    if dc_max > surrogate.max_flexibility * (1 + 1e-9):
        raise ValueError(f"the prior box reaches ΔC = {dc_max:.4g} m/N (depth "
                         f"{d_hi:g} m at {l_hi:g} m), beyond the surrogate's "
                         f"{surrogate.max_flexibility:.4g} m/N: allowed a box inside the "
                         "surrogate (a smaller depth_range, or a surrogate with a larger "
                         "max_depth).")
    n = disk.n_blades
    z = jnp.asarray(np.concatenate([base.values()[idx].ravel(), cur.values()[idx].ravel()]))
    key = tuple(int(i) for i in idx)

    def loglik(values):  # (N, len(values)): log p(readings | blade, ΔC)
        return np.asarray(_likelihoods(surrogate, key, noise, z, sigma, np.arange(n),
                                       values, model_error)).T

    # The hypotheses' likelihood depends on (blade, ΔC) alone, and the readings pin ΔC far
    # more narrowly than a depth × location grid resolves it (its cells' ΔC are 5–10 % apart;
    # a 90 % interval of the stiffness loss is ~0.2 % points wide), so it is evaluated on a
    # line of ΔC: coarse over [0, ΔC_max], then fine where it is within LINE_SPAN of its
    # maximum. The box's uniform prior enters as the prior mass of ΔC in each cell of that
    # line (`_flexibility_prior`, exact up to quadrature). Midpoints of 40 × 40 cells made the
    # 90 % intervals of ΔC hold 85–87 % of the truths (STUDIES.md §2).
    coarse = np.linspace(0.0, dc_max, LINE_POINTS)
    ll_coarse = loglik(coarse)
    near = np.flatnonzero(ll_coarse.max(axis=0) >= ll_coarse.max() - LINE_SPAN)
    lo = coarse[max(near[0] - 1, 0)]
    hi = coarse[min(near[-1] + 1, LINE_POINTS - 1)]
    fine = np.linspace(lo, hi, LINE_POINTS)
    line, first = np.unique(np.concatenate([coarse, fine]), return_index=True)
    ll_line = np.concatenate([ll_coarse, loglik(fine)], axis=1)[:, first]  # (N, L)
    edges = np.concatenate([[0.0], 0.5 * (line[1:] + line[:-1]), [dc_max]])
    prior = np.diff(_flexibility_prior(disk, edges, (d_lo, d_hi), (l_lo, l_hi)))  # (L,)
    # ΔC = 0: no crack. The independent and pairwise models read the baseline in one frame
    # for every blade, so any blade's value is it. The full model turns the readings to each
    # blade's frame, where the intact disk's model (cyclically symmetric but for its fit's
    # noise) differs a little: the average likelihood over the frames, so that no frame's
    # noise makes "no crack" look less likely than a tiny crack in its own blade.
    ll0 = (float(np.logaddexp.reduce(ll_line[:, 0]) - math.log(n)) if model_error == "full"
           else float(ll_line[0, 0]))
    with np.errstate(divide="ignore"):
        log_prior = np.log(prior)
    log_post = ll_line + log_prior + math.log((1 - prior_no_crack) / n)  # (N, L)
    log_none = ll0 + math.log(prior_no_crack)
    top = max(log_post.max(), log_none)
    post_line = np.exp(log_post - top)
    none = math.exp(log_none - top)
    total = post_line.sum() + none
    blade_p = post_line.sum(axis=1) / total
    p_none = none / total
    verdict = -1 if p_none >= blade_p.max() else int(np.argmax(blade_p))
    map_blade = int(np.argmax(blade_p))
    # given a crack: the posterior over (blade, ΔC), and over depth × location by the
    # likelihood at each point's ΔC (linear in between the line's points)
    w = (post_line / post_line.sum()).ravel()

    def at(values):  # (N, *values.shape): the log-likelihood at ΔC `values`, per blade
        return np.stack([np.interp(values, line, ll_line[b]) for b in range(n)])

    ll = at(dc)  # (N, na, nl) on the reported grid
    fa = _midpoints(d_lo, d_hi, MARGINAL_POINTS)
    fl = _midpoints(l_lo, l_hi, MARGINAL_POINTS)
    # ΔC = c_θ(a)·l_c²: c_θ on the fine depths once (its crack model is the costly part)
    ll_fine = at(flexibility(disk, fa, 1.0)[:, None] * fl[None, :] ** 2)
    post_fine = np.exp(ll_fine - ll_fine.max()).sum(axis=0)  # every blade, given a crack
    mist = identify_mistuning(disk, base, surrogate=surrogate, features=features,
                              mistuning_std=sigma)
    k = mist.stiffness[:, None]  # (N, 1) against the line (L,)
    dcs = np.broadcast_to(line, (n, line.size))
    loss = dcs * k / (1.0 + dcs * k)
    ll_b = ll[map_blade]
    post_b = np.exp(ll_b - ll_b.max())
    return CrackIdentification(
        verdict=verdict, blade_probability=blade_p, no_crack_probability=float(p_none),
        stiffness_loss=_quantiles(loss.ravel(), w), flexibility=_quantiles(dcs.ravel(), w),
        depth=_cell_quantiles(fa, post_fine.sum(axis=1)),
        location=_cell_quantiles(fl, post_fine.sum(axis=0)),
        depths=depths, locations=locations, posterior=post_b / post_b.sum(),
        misfit=-2.0 * (ll_b - ll_b.max()), map_blade=map_blade, mistuning=mist,
        log_likelihood_no_crack=ll0, log_likelihood=ll, _disk=disk)
