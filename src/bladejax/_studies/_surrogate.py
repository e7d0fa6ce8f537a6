"""A surrogate of the disk's features as a function of the crack's stiffness loss and the blade
mistuning, fitted to one batched sweep (issue 27; MODEL.md §2–3, §7).

Why a surrogate of this form:

- **Depth and location enter only through ΔC.** The equations of motion see a crack only
  through the open stiffness of the cracked blade, k_c = 1/(1/k_i + ΔC) with ΔC = c_θ(a)·l_c²
  (MODEL.md §3; `_dynamics._assemble`). Every feature is therefore a function of ΔC, the
  cracked blade and the mistuning, and of nothing else about the crack: the surrogate is 1-D in
  ΔC, and depth and location are separated by no measurement (curves of equal ΔC).
- **Cyclic symmetry.** Blade i is excited with the phase 2π·E0·i/N and coupled to i ± 1
  cyclically, so renumbering the blades by j is a time shift of the excitation: the features
  of a crack in blade j of a disk with mistuning δk are those of a crack in blade 0 of the disk
  with mistuning roll(δk, −j), renumbered back (`np.roll(·, j)` on the blade axis). One sweep
  with the crack in blade 0 serves every candidate blade.
- **Linear in the mistuning, at each ΔC.** The mistuning is small (σ of 1 %); at each ΔC of a
  grid, the features of `n_seeds` mistuned disks (the sweep's seeds, whose stiffness factors
  δk = `mistuning_factors(disk, seed)` are known) are fitted by least squares as
  y = c(ΔC) + J(ΔC)·δk. The fit's leave-one-out errors are the surrogate's model error per
  feature and blade (`model_std`), used as a noise floor by the identification.
- Between the ΔC nodes, c and J are interpolated by a natural cubic spline in u = ΔC·k_r /
  (1 + ΔC·k_r), the stiffness loss of the tuned blade (the features are smoother in u than in
  ΔC). Its error is estimated by leaving each interior node out (the error of a spline of
  twice the spacing) and dividing by 16 (the h⁴ order of a cubic spline), added to
  `model_std` in quadrature: a heuristic, checked by the evaluation (docs/identification.md).

Features are the 6 per blade of `FEATURES`: the trunk amplitude (max − min)/2 and 1x … 5x (m).
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._model._beam import mistuning_factors, rotating_stiffness
from .._model._crack import _crack_compliance
from .._model._disk import Disk, one_disk
from .._io._results import SweepResult
from .._engine._run import Run, refuses_removed_keywords
from .._engine._solve import SolveOptions
from ._sweep import sweep
from .._validate import instance, integer, real, seed as check_seed

#: The features a surrogate holds, per blade, in this order (m).
FEATURES = ("amplitude", "1x", "2x", "3x", "4x", "5x")
#: Largest crack depth of the default prior box, as a share of the thickness H (-).
DEFAULT_DEPTH_FRACTION = 0.6
#: Stiffness losses u of the nodes `crack_surrogate` adds below its equally spaced ones (-).
#: The first, a crack of 0.2 % loss, measures the floor of the change between two readings
#: (two solves' independent integration errors), which node 0 cannot (one solve read twice):
#: `CrackSurrogate.covariance` uses it below that node. Without them the full model's change
#: d² on 200 solved disks was 83 and 98 (χ²₁₂: 12) for losses below 1 % and 1–5 %; with
#: them 8.2 at 1–5 % (STUDIES.md §2).
SMALL_LOSSES = (0.002, 0.01, 0.03)


@eqx.filter_jit
def _compliances(disk, depths):
    return jax.vmap(lambda a: _crack_compliance(disk, a))(depths)


def flexibility(disk: Disk, depth, location) -> np.ndarray:
    """ΔC = c_θ(a)·l_c² (m/N) for arrays of depths a (m) and locations l_c (m), broadcast
    (MODEL.md §3); unchecked (the callers check the ranges)."""
    depth, location = np.broadcast_arrays(np.asarray(depth, float), np.asarray(location, float))
    c = _compliances(disk, jnp.asarray(depth.ravel()))
    return np.asarray(c).reshape(depth.shape) * location**2


def depth_for(disk: Disk, target, location: float) -> np.ndarray:
    """The depths a (m) with c_θ(a)·location² = target ΔC (m/N), by bisection on [0, H)
    (ΔC rises monotonically with a)."""
    target = np.atleast_1d(np.asarray(target, float))
    lo, hi = np.zeros_like(target), np.full_like(target, float(disk.thickness) * (1 - 1e-9))
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        above = flexibility(disk, mid, location) > target
        hi, lo = np.where(above, mid, hi), np.where(above, lo, mid)
    return 0.5 * (lo + hi)


def _natural_spline(x, y):
    """Second derivatives at the nodes of the natural cubic spline through (x, y) along axis 0
    (y of any trailing shape)."""
    n = x.size
    h = np.diff(x)
    a = np.zeros((n, n))
    r = np.zeros((n,) + y.shape[1:])
    a[0, 0] = a[-1, -1] = 1.0
    for i in range(1, n - 1):
        a[i, i - 1], a[i, i], a[i, i + 1] = h[i - 1], 2 * (h[i - 1] + h[i]), h[i]
        r[i] = 6 * ((y[i + 1] - y[i]) / h[i] - (y[i] - y[i - 1]) / h[i - 1])
    return np.linalg.solve(a, r.reshape(n, -1)).reshape(y.shape)


def _spline_eval(x, y, m, u):
    """The natural spline (nodes x, values y, second derivatives m) at u (scalar, jnp);
    clamped to the nodes' range. Jittable, differentiable in u."""
    u = jnp.clip(u, x[0], x[-1])
    i = jnp.clip(jnp.searchsorted(x, u, side="right") - 1, 0, x.size - 2)
    h = x[i + 1] - x[i]
    t0, t1 = (x[i + 1] - u) / h, (u - x[i]) / h
    return (t0 * y[i] + t1 * y[i + 1]
            + ((t0**3 - t0) * m[i] + (t1**3 - t1) * m[i + 1]) * h**2 / 6.0)


class CrackSurrogate(eqx.Module):
    """Features of a mistuned disk with a crack in one blade, as a function of ΔC (module
    docstring). Arrays are numpy; `predict` is jittable.

    **Fields:** `disk`, `options` (the SolveOptions of the sweep it was fitted to: readings
    must come from the same window); `flexibility` ΔC of the nodes (m/N), shape (G,), the first
    0; `loss` u = ΔC·k_r/(1 + ΔC·k_r) of the nodes (-); `centre` (G, 6, N): the features (m) of
    the disk with δk = 0 and the crack in blade 0; `jacobian` (G, 6, N, N): ∂feature/∂δk_m (m);
    `model_std` (G, 6, N): the surrogate's error per feature and blade (m), leave-one-out over
    the seeds plus the interpolation estimate (`fit_std`, `interpolation_std` its parts);
    `model_corr` (G, 6, N): the correlation of that error with the intact disk's (same
    mistuning), over the seeds, capped at ±0.99; `residuals` (G, S, 6, N): the fit's
    leave-one-out residuals per node and seed (m), from which `covariance` estimates the
    error's covariance across blades and readings; `n_seeds`: the mistuned disks per node;
    `tuned_stiffness` k_r (N/m); `location`: the crack location of the sweep (m), `depths`
    its depths (m); `sweep` the
    `SweepResult` it was fitted to (save it with `.sweep.save(path)`, refit with
    `fit_surrogate(bladejax.load(path))`).
    """

    disk: Disk
    options: SolveOptions = eqx.field(static=True)
    flexibility: np.ndarray
    loss: np.ndarray
    centre: np.ndarray
    jacobian: np.ndarray
    model_std: np.ndarray
    model_corr: np.ndarray
    fit_std: np.ndarray
    interpolation_std: np.ndarray
    residuals: np.ndarray
    n_seeds: int = eqx.field(static=True)
    tuned_stiffness: float = eqx.field(static=True)
    location: float = eqx.field(static=True)
    depths: np.ndarray
    splines: tuple  # the natural splines' second derivatives of centre, jacobian, model_std
    sweep: SweepResult | None = None

    @property
    def n_blades(self) -> int:
        return self.centre.shape[-1]

    @property
    def max_flexibility(self) -> float:
        """The largest ΔC the surrogate covers (m/N)."""
        return float(self.flexibility[-1])

    def loss_of(self, dc):
        """u = ΔC·k_r/(1 + ΔC·k_r), the stiffness loss of a tuned blade (-), for ΔC (m/N)."""
        kr = self.tuned_stiffness
        return dc * kr / (1.0 + dc * kr)

    def _splines(self):
        x = jnp.asarray(self.loss)
        return x, [(jnp.asarray(y), jnp.asarray(m)) for y, m in zip(
            (self.centre, self.jacobian, self.model_std), self.splines)]

    def at(self, dc):
        """(centre (6, N), jacobian (6, N, N), model_std (6, N)) at ΔC = `dc` (m/N), crack in
        blade 0; jittable. The model error is interpolated linearly (it is a noisy estimate:
        a spline could overshoot below zero) and kept above 1e-9 of the feature's centre
        value plus 1e-15 m (an exact zero would make the likelihood singular)."""
        x, parts = self._splines()
        u = self.loss_of(jnp.asarray(dc))
        (c, mc), (j, mj), (s, _) = parts
        centre = _spline_eval(x, c, mc, u)
        std = _linear(u, x, s)
        return centre, _spline_eval(x, j, mj, u), std + 1e-9 * jnp.abs(centre) + 1e-15

    def correlation(self, dc):
        """(6, N): the correlation of the surrogate's error at ΔC = `dc` with its error on the
        intact disk of the same mistuning, per feature and blade (crack in blade 0),
        interpolated linearly in u; jittable."""
        return _linear(self.loss_of(jnp.asarray(dc)), jnp.asarray(self.loss),
                       jnp.asarray(self.model_corr))

    def covariance(self, dc, idx):
        """(2F, 2F), F = len(idx)·N: the covariance of the surrogate's error in the two
        readings of one disk, [intact (F); cracked at ΔC = `dc` (F)], features `idx` (a tuple
        of indices into `FEATURES`) × blades, crack in blade 0 (m²); jittable.

        Estimated from the leave-one-out residuals of the same seeds at node 0 and at each
        crack node, linear in u between the nodes, scaled by (ν + 1)/(ν − 2F − 1) (ν = S − N
        − 1, the residuals' degrees of freedom): the covariance of the predictive distribution
        when the covariance is itself estimated (a multivariate t, here the Gaussian of the
        same covariance). The spline's own error between the nodes (`interpolation_std`) is
        added to the cracked reading's variances. Below the first crack node the first
        node's is used: at node 0 the fit sees one solve read twice, where two readings of a
        real disk are two solves whose independent integration errors are the floor of their
        change (the first node, a small crack, measures it). Needs ν > 2F + 1
        (`full_covariance_seeds`)."""
        res = jnp.asarray(self.residuals)[:, :, jnp.asarray(idx), :]
        g, s = res.shape[:2]
        res = res.reshape(g, s, -1)
        f = res.shape[-1]
        nu = s - self.n_blades - 1
        joint = jnp.concatenate([jnp.broadcast_to(res[:1], res.shape), res], axis=-1)
        nodes = jnp.einsum("gsi,gsj->gij", joint, joint) / s * ((nu + 1) / (nu - 2 * f - 1))
        x = jnp.asarray(self.loss)
        u = jnp.clip(self.loss_of(jnp.asarray(dc)), x[1], x[-1])
        if g == 2:  # one crack node: its covariance everywhere
            k, w = 2, jnp.zeros(())
            nodes = jnp.concatenate([nodes, nodes[1:]])
        else:
            k = jnp.clip(jnp.searchsorted(x, u), 2, g - 1)
            w = jnp.where(u <= x[1], 0.0, (u - x[k - 1]) / (x[k] - x[k - 1]))
        # the spline's own error between the nodes (`interpolation_std`), in the cracked
        # reading only (the intact one is a node)
        between = _linear(self.loss_of(jnp.asarray(dc)), x,
                          jnp.asarray(self.interpolation_std)[:, jnp.asarray(idx), :])
        extra = jnp.concatenate([jnp.zeros(f), between.ravel() ** 2])
        return (1.0 - w) * nodes[k - 1] + w * nodes[k] + jnp.diag(extra)

    def predict(self, blade, dc, deviation):
        """Features (6, N) (m) of the disk with stiffness factors `deviation` δk (N,) (-) and
        a crack of flexibility `dc` (m/N) in blade `blade` (0 … N−1; `dc` = 0: intact).
        Jittable (blade may be traced)."""
        # As arrays: `filter_jit` would take Python numbers as static and compile once per
        # (blade, ΔC) — once per call in a loop over disks.
        return _predict(self, jnp.asarray(blade), jnp.asarray(dc, jnp.result_type(float)),
                        jnp.asarray(deviation, jnp.result_type(float)))


def _linear(u, x, table):
    """`table` (G, ...) given at the nodes' losses `x` (G,), linearly interpolated at `u`."""
    flat = table.reshape(table.shape[0], -1)
    return jax.vmap(lambda col: jnp.interp(u, x, col), in_axes=1)(flat).reshape(table.shape[1:])


def full_covariance_seeds(n_blades: int, n_features: int) -> int:
    """The fewest seeds a surrogate needs for `CrackSurrogate.covariance` of `n_features`
    features per blade: ν = S − N − 1 > 2F + 1 with F = n_features · N."""
    return 2 * n_features * n_blades + n_blades + 3


@eqx.filter_jit
def _predict(surrogate, blade, dc, deviation):
    c, j, _ = surrogate.at(dc)
    local = jnp.roll(jnp.asarray(deviation), -blade)
    return jnp.roll(c + j @ local, blade, axis=-1)


def fit_surrogate(result: SweepResult) -> CrackSurrogate:
    """Fit a `CrackSurrogate` to a sweep: one location, the crack in blade 0, depths whose ΔC
    are the nodes, and ≥ N + 2 seeds of a disk with `mistuning_std` > 0 (`SweepResult`, e.g.
    `load`-ed from the file of `crack_surrogate(..., ).sweep`). Cases that failed are left out
    (a seed is dropped from every node where any of its cases failed)."""
    instance("result", result, SweepResult, "a bladejax.SweepResult")
    disk = result.disk
    n = disk.n_blades
    if result.locations.size != 1 or result.crack_blade != 0:
        raise ValueError(f"fit_surrogate: the sweep has {result.locations.size} locations and "
                         f"crack_blade = {result.crack_blade}: allowed one location and "
                         "crack_blade = 0 (cyclic symmetry gives the other blades).")
    if not float(disk.mistuning_std) > 0:
        raise ValueError(f"fit_surrogate: Disk.mistuning_std = {disk.mistuning_std!r}: allowed "
                         "> 0 (the mistuning Jacobian is fitted over mistuned disks).")
    ok = np.all(result.ok[:, 0, :], axis=0)
    seeds = np.asarray(result.seeds)[ok]
    if seeds.size < n + 2:
        raise ValueError(f"fit_surrogate: {seeds.size} seeds solved at every depth: allowed at "
                         f"least N + 2 = {n + 2} (N + 1 coefficients per feature, and one "
                         "more for the leave-one-out error).")
    location = float(result.locations[0])
    depths = np.concatenate([[0.0], np.asarray(result.depths, float)])
    order = np.argsort(depths)
    depths = depths[order]
    dc = np.concatenate([[0.0], flexibility(disk, depths[1:], location)])
    if np.any(np.diff(dc) <= 0):
        raise ValueError(f"fit_surrogate: depths = {result.depths!r} must be distinct and > 0.")

    def feats(f):  # (..., N), (..., N, 5) → (..., 6, N)
        return np.concatenate([np.asarray(f.amplitude)[..., None, :],
                               np.swapaxes(np.asarray(f.harmonics), -1, -2)], axis=-2)

    y = np.concatenate([feats(result.reference)[None], feats(result.cracked)[:, 0]])[order]
    y = y[:, ok]  # (G, S, 6, N)
    dk = np.stack([np.asarray(mistuning_factors(disk, int(s))) for s in seeds])  # (S, N)
    x = np.concatenate([np.ones((seeds.size, 1)), dk], axis=1)  # (S, N + 1)
    g, s = y.shape[:2]
    flat = y.reshape(g, s, -1)  # (G, S, 6N)
    coef = np.stack([np.linalg.lstsq(x, flat[k], rcond=None)[0] for k in range(g)])
    hat = np.einsum("sp,pq,tq->st", x, np.linalg.pinv(x.T @ x), x)
    resid = flat - np.einsum("sp,gpf->gsf", x, coef)
    loo = resid / (1.0 - np.diag(hat))[None, :, None]
    fit_std = np.sqrt(np.mean(loo**2, axis=1)).reshape(g, 6, n)
    # The error of a cracked case and of its intact disk (same seed) are largely one error
    # (the same mistuning's departure from the linear model): their correlation over the
    # seeds, capped at 0.99 (1 at ΔC = 0, where they are one case) so that the difference of
    # two readings is never taken as exact.
    centred = loo - loo.mean(axis=1, keepdims=True)
    cov = np.mean(centred * centred[:1], axis=1)
    sd = np.sqrt(np.mean(centred**2, axis=1))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = np.where(sd * sd[:1] > 0, cov / (sd * sd[:1]), 0.0)
    model_corr = np.clip(corr, -0.99, 0.99).reshape(g, 6, n)
    centre = coef[:, 0].reshape(g, 6, n)
    jac = np.moveaxis(coef[:, 1:].reshape(g, n, 6, n), 1, -1)  # (G, 6, N, N)

    kr = float(rotating_stiffness(disk))
    u = dc * kr / (1.0 + dc * kr)
    interp = np.zeros_like(centre)
    for k in range(1, g - 1):  # leave node k out, predict it from the others
        keep = np.arange(g) != k
        m = _natural_spline(u[keep], centre[keep])
        interp[k] = np.abs(np.asarray(_spline_eval(
            jnp.asarray(u[keep]), jnp.asarray(centre[keep]), jnp.asarray(m), u[k])) - centre[k]
        ) / 16.0
    if g > 2:  # the end nodes: their neighbours' estimate
        interp[0], interp[-1] = interp[1], interp[-2]
    model_std = np.sqrt(fit_std**2 + interp**2)
    return CrackSurrogate(disk=disk, options=result.options, flexibility=dc, loss=u,
                          centre=centre, jacobian=jac, model_std=model_std,
                          model_corr=model_corr, fit_std=fit_std,
                          interpolation_std=interp, residuals=loo.reshape(g, s, 6, n),
                          n_seeds=int(seeds.size), location=location,
                          tuned_stiffness=kr,
                          depths=depths, sweep=result, splines=tuple(
                              _natural_spline(u, y) for y in (centre, jac, model_std)))


@refuses_removed_keywords
def crack_surrogate(disk: Disk, *, n_nodes: int = 7, max_depth: float | None = None,
                    small_losses: tuple = SMALL_LOSSES, n_seeds: int | None = None,
                    base_seed: int = 1000,
                    options: SolveOptions | None = None, run: Run | None = None,
                    **solve) -> CrackSurrogate:
    """Solve the sweep a `CrackSurrogate` is fitted to, and fit it (the one-time precompute
    of `identify_crack`).

    The crack is in blade 0 at l_c = L (the blade's root end, where a crack of a given depth is
    most flexible), at the `n_nodes` − 1 depths whose stiffness loss u is equally spaced in
    (0, u_max], u_max the loss of a crack of `max_depth` at L: so every crack of depth ≤
    `max_depth` anywhere on the blade is inside the surrogate's range; and at the
    `small_losses` below the first of those (`SMALL_LOSSES`). Each depth and the intact
    blade are solved on `n_seeds` mistuned disks (seeds `base_seed` …).

    **Arguments:** `disk` (its `mistuning_std` must be > 0); `n_nodes` equally spaced ΔC
    nodes, 3 … 50 (the first is the intact blade); `max_depth` (m) in (0, H), default 0.6·H;
    `small_losses`: a tuple of stiffness losses in (0, 1), increasing, those at or above
    the first equally spaced node dropped (() for none); `n_seeds` ≥ N + 2, default 8N: the
    default `identify_crack(model_error="full")` needs more than 2F + N + 2 for F features ×
    N blades (at least 39 for the 1x of 12 blades), and its covariance is inflated by
    (ν + 1)/(ν − 2F − 1), ν = n_seeds − N − 1 (1.45 at the default, 14 at 40 seeds);
    `base_seed` in [0, 2**63); `options` / `**solve`, `run` (a `Run`): as `sweep`. Cost:
    n_seeds × (n_nodes + len(small_losses)) solves (960 for the Table 1 disk, about 7 min on
    2 cores).
    """
    instance("disk", disk, Disk, "a bladejax.Disk")
    one_disk("crack_surrogate", disk)
    n = disk.n_blades
    integer("n_nodes", n_nodes, low=3, high=50)
    n_seeds = 8 * n if n_seeds is None else n_seeds
    if not isinstance(small_losses, tuple):
        raise TypeError(f"small_losses = {small_losses!r}: allowed a tuple of stiffness "
                        "losses in (0, 1), increasing.")
    for i, v in enumerate(small_losses):
        real(f"small_losses[{i}]", v, low=0.0 if i == 0 else small_losses[i - 1], high=1.0,
             low_open=True, high_open=True)
    integer("n_seeds", n_seeds, low=n + 2, unit=f"for a disk of {n} blades",
            why="N + 1 coefficients per feature, and one more for the leave-one-out error")
    check_seed("base_seed", base_seed)
    h = float(disk.thickness)
    max_depth = DEFAULT_DEPTH_FRACTION * h if max_depth is None else max_depth
    real("max_depth", max_depth, "m", low=0.0, high=h, low_open=True, high_open=True)
    location = float(disk.length)
    kr = float(rotating_stiffness(disk))
    u_max = float(flexibility(disk, max_depth, location)) * kr
    u_max = u_max / (1.0 + u_max)
    u = np.linspace(0.0, u_max, int(n_nodes))[1:]
    u = np.concatenate([[v for v in small_losses if v < u[0]], u])
    depths = depth_for(disk, u / (kr * (1.0 - u)), location)
    depths[-1] = min(depths[-1], max_depth)
    result = sweep(disk, depths=depths, locations=[location],
                   seeds=range(int(base_seed), int(base_seed) + int(n_seeds)), crack_blade=0,
                   options=options, run=run, **solve)
    return fit_surrogate(result)

