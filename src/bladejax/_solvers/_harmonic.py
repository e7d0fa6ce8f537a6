"""Harmonic balance: the T-periodic steady state of the disk, directly (issue 13).

The unknowns are the Fourier coefficients (`_fourier.py`: K = 2H + 1 per signal) of x_t and x_b of
every blade, shape (2, N, K). The residual is the Galerkin projection of MODEL.md §6 onto the
first H harmonics, in newtons:

    R = m ⊙ (D² c) − project(m ⊙ a(t_j, y(t_j))),

with a the accelerations of `equations_of_motion` (the very same function the time integration
integrates: every force law, regularisation and breathing law is reused, none re-derived),
evaluated at M = `samples_per_period` instants of the period (alternating frequency–time, AFT).
The shroud slider state w has memory: it is marched along the period (RK4, `slider_substeps`
steps per AFT interval, d(t) and ḋ(t) synthesised exactly at every stage) from w = 0 through
`slider_periods` periods, and the last period is used (a slider that slips once a period has
forgotten its start by then).

The Jacobian is assembled from its structure, never by differentiating the whole residual:
the accelerations at each instant depend on the state of a blade and its two neighbours, so a
few colour-grouped jvps give every pointwise derivative, and the projected block of
"multiply by ∂a/∂y(t)" is a gather of the harmonics of ∂a/∂y (`_fourier.product_block`); the
slider's memory enters through the jvp of the march (K directions); the result is a cyclic
block-tridiagonal matrix with blocks of 2K (`_cyclic.py`). Newton with a backtracking line
search starts from c = 0, so its first step is the linear (stuck, gaps open) solution.

Every converged case is checked against a second solve with fewer harmonics (`Status.TRUNCATED` where
they differ by more than the accuracy criterion), and the solution is differentiable with
respect to the system's arrays by the implicit function theorem (`_implicit`,
`periodic_sensitivities`), with the same structured Jacobian and block solve.
"""

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float, Int

from ._cyclic import cyclic_block_solve
from .._model._disk import Crack, Disk, one_disk
from .._model._dynamics import BladedDiskSystem, _assemble, equations_of_motion
from .._status import Status
from ._features import steadiness
from .._config import register
from ._steady import AbstractSteadyStateSolver, Window
from .._validate import (boolean, fits_in_memory, float64_solve, host_float, instance, integer,
                        is_traced, real, seed as check_seed)
from ._fourier import (amplitudes, derivative, derivative_matrix, n_coefficients, product_block,
                       project, synthesize)

CHECKED_HARMONICS = 5  # the features the truncation check covers: 1x … 5x of every trunk
CONTINUATION_TOLERANCE = 1e-6  # max|R|/f0 of the smoothed solves that start the next one
MAX_TOLERANCE = 1e-3  # Newton's stopping residual max|R|/f0: above, it exceeds the criterion
MAX_SLIDER_PERIODS = 100  # the slider march's periods (default 2): a Python loop, traced
MAX_CONTINUATION = 20  # continuation factors (default 6): one traced Newton solve each


@register
class HarmonicBalance(AbstractSteadyStateSolver):
    """The harmonic balance method with AFT: a solver for the T-periodic steady state.

    Pass it as `solver=` to `simulate`, `sweep`, `montecarlo` (or `--solver HarmonicBalance`).
    The steady window is then synthesised from the Fourier coefficients at the window's sample
    times, so its 1x…Hx harmonics are exactly those of the solution; `num_steps` reports Newton
    iterations (residual evaluations) and `Status.NOT_CONVERGED` a case that did not converge.

    **Arguments:**

    - `harmonics`: H, harmonics kept (1x … Hx plus the mean), ≥ 1.
    - `samples_per_period`: M, AFT time samples per period, > 4H (products of two truncated
      series must not alias in the Jacobian) and even.
    - `tolerance`: Newton stops when max|R| ≤ tolerance · f0 (R the projected force residual in
      N, f0 the airflow force amplitude), in (0, 1e-3].
    - `max_iterations`: residual evaluations per Newton solve (each continuation level and the
      final one) before a case is declared not converged, in [1, 2**31 − 1].
    - `continuation`: factors (> 1, decreasing) by which every contact law is first made
      smoother (`_relaxed`: slip velocities × factor, the Jenkins exponent and the memoryless
      law's sharpness ÷ factor, not below 1), one Newton solve each, to reach the disk's own
      laws (empty: none; at most 20).
    - `slider_substeps`: RK4 steps of the shroud slider march per AFT interval, ≥ 1.
    - `slider_periods`: periods the slider is marched (the last one is used), in [2, 100].
    - `truncation_check`: solve the case a second time with H_c = ⌊`check_fraction`·H⌋
      harmonics (same continuation) and give it `Status.TRUNCATED` where the two solutions
      differ by more than the accuracy criterion in what the result claims: each trunk's
      claimed harmonics (max(0.1 % of itself, 1e-5 of the trunk's 1x)) and its amplitude
      (0.1 %) (`solve_periodic`); bool.
    - `check_fraction`: H_c / H of that check, in (0, 1).
    - `claimed`: how many of 1x…5x the result reports as features, in [1, 5]. The
      default 1 reports the 1x and the amplitude, what the method is for (its 2x–5x fall only
      as H^-1.4 at the default laws: docs/harmonic_balance.md); the unclaimed harmonics are
      NaN in the features (and the spectrum above the last claimed one), never a number
      outside the criterion. Asked for (2 … 5), they are reported and judged by the check,
      and a case whose 2x–5x miss the criterion is `Status.TRUNCATED`. The crack criterion
      (2x) of `sweep` and `montecarlo` needs at least 2.
    """

    # Defaults from the truncation study at the default laws (docs/harmonic_balance.md,
    # 2026-12-17). M must resolve the sharp regularisations (a 2e-5 m/s tanh against tenon
    # velocities of ~40 mm/s): with M = 64 Newton stalls at max|R| ≈ 0.2·f0 on every level;
    # M = 4096 and 8192 give the same harmonics to 3 digits (H = 10). No practical H meets
    # the accuracy criterion on 2x–5x (H = 30: 2x, 4x still 24× over it), so H is the cheapest
    # with 1x inside it (H = 10: 0.44 of the allowance); the truncation check flags the rest.
    harmonics: int = eqx.field(default=10, static=True)
    samples_per_period: int = eqx.field(default=4096, static=True)
    # A value, not structure: an input of the compiled programs (the chunk's, the curve's).
    tolerance: float = eqx.field(default=1e-9, converter=host_float)
    max_iterations: int = eqx.field(default=40, static=True)
    slider_substeps: int = eqx.field(default=1, static=True)
    slider_periods: int = eqx.field(default=2, static=True)
    continuation: tuple[float, ...] = eqx.field(default=(500.0, 158.0, 50.0, 15.8, 5.0, 1.58),
                                                static=True)
    truncation_check: bool = eqx.field(default=True, static=True)
    check_fraction: float = eqx.field(default=0.5, static=True)
    claimed: int = eqx.field(default=1, static=True)

    def __check_init__(self):
        # Upper bounds (issue 22): Newton counts its iterations in int32; the slider periods
        # and the continuation levels are Python loops, each one more copy of a march or of a
        # Newton solve in the traced program (the program grows with the count). The sizes
        # (harmonics, samples) are bounded by the memory check of every solve instead.
        for name, low in (("harmonics", 1), ("slider_substeps", 1), ("samples_per_period", 1)):
            integer(f"HarmonicBalance.{name}", getattr(self, name), low=low)
        integer("HarmonicBalance.max_iterations", self.max_iterations, low=1, high=2**31 - 1,
                why="Newton counts its iterations in int32")
        integer("HarmonicBalance.slider_periods", self.slider_periods, low=2,
                high=MAX_SLIDER_PERIODS, why="each period is one more march in the program")
        boolean("HarmonicBalance.truncation_check", self.truncation_check)
        integer("HarmonicBalance.claimed", self.claimed, low=1, high=CHECKED_HARMONICS,
                why="the features are 1x…5x")
        real("HarmonicBalance.check_fraction", self.check_fraction, low=0.0, high=1.0,
             low_open=True, high_open=True)
        real("HarmonicBalance.tolerance", self.tolerance, low=0.0, high=MAX_TOLERANCE,
             low_open=True, why="a residual above 0.1 % of the force is above the accuracy "
             "criterion of the features")
        m, h = self.samples_per_period, self.harmonics
        if m <= 4 * h or m % 2:
            raise ValueError(f"HarmonicBalance.samples_per_period = {m!r} is out of range: "
                             f"allowed even integers > 4·harmonics = {4 * h}.")
        steps = instance("HarmonicBalance.continuation", self.continuation, tuple,
                         "a tuple of numbers, each > 1, strictly decreasing")
        for i, factor in enumerate(steps):
            real(f"HarmonicBalance.continuation[{i}]", factor, low=1.0, low_open=True)
        if list(steps) != sorted(steps, reverse=True) or len(set(steps)) != len(steps):
            raise ValueError(f"HarmonicBalance.continuation = {steps!r} is out of range: "
                             "allowed factors > 1, strictly decreasing.")
        if len(steps) > MAX_CONTINUATION:
            raise ValueError(f"HarmonicBalance.continuation = {steps!r} has {len(steps)} "
                             f"factors: allowed at most {MAX_CONTINUATION} (each is a Newton "
                             "solve of its own in the traced program).")

    def claimed_harmonics(self) -> int:
        return self.claimed

    def check_options(self, options):
        # Before any solve (SolveOptions.__check_init__; the window checks again).
        if options.samples_per_period <= 2 * self.harmonics:
            raise ValueError(f"samples_per_period = {options.samples_per_period} cannot hold "
                             f"the solver's HarmonicBalance.harmonics = {self.harmonics}: "
                             f"allowed > 2 x harmonics = {2 * self.harmonics}.")

    def working_bytes(self, n_blades: int, options=None) -> int:
        """A lower bound of the bytes one Newton step of one case holds (float64; the memory
        check of every solve, before anything is allocated): at the M AFT samples the pointwise
        derivatives (M, 5 rows × at least 2 colours, 2, N), the slider march's derivatives
        (K, M, N) and its inputs (d, v at 2·M·S points and six stage arrays of M·S, S the
        substeps), and the Jacobian's cyclic blocks (N, 3, 2K, 2K) (`_residual_and_jacobian`)."""
        m, k = self.samples_per_period, n_coefficients(self.harmonics)
        return 8 * n_blades * ((20 + k + 10 * self.slider_substeps) * m + 12 * k * k)

    def default_tolerances(self):
        # Not used by the solve (Newton has its own `tolerance`): what SolveOptions records.
        return 1e-6, 1e-9

    def window(self, system, y0, ts, period, options):
        """The window synthesised from the harmonic balance solution, at the window's times
        (`y0` and `ts` unused). The window starts after whole periods, so sample j has the
        phase 2π·(j mod spp)/spp; its FFT harmonics are the solution's own as long as the
        window resolves them (spp > 2H)."""
        self.check_options(options)  # SolveOptions checked it already; options built otherwise
        spp = options.samples_per_period
        j = np.arange(options.window_periods * spp) % spp
        phases = jnp.asarray(2.0 * np.pi * j / spp, dtype=system.blade_stiffness.dtype)
        solution = solve_periodic(system, self)
        ys = periodic_window(solution, phases)
        nan = jnp.full((), jnp.nan, ys.dtype)
        # No state to hand on: a warm start needs a time integration (check_warm_start).
        return Window(ys, solution.status, solution.iterations,
                      jnp.full((5, system.n_blades), jnp.nan, ys.dtype),
                      steadiness(ys[:, 1], options.window_periods), nan, nan, nan)


class PeriodicSolution(eqx.Module):
    """A harmonic balance solution of one case (leading batch axes allowed).

    `coefficients` (m), shape (2, N, K): rows x_t, x_b, real Fourier coefficients
    `[a_0, a_1 … a_H, b_1 … b_H]` of x(ωt); `residual` max|R| / f0 (dimensionless);
    `iterations` residual evaluations (the truncation check's included); `truncation` the
    truncation check's estimate (`solve_periodic`), the worst over trunks and 1x…5x of
    |A_k(H) − A_k(H_c)| / max(10⁻³·A_k(H), 10⁻⁵·A_1(H)) (dimensionless; > 1 fails; inf if
    the check's solve did not converge; 0 without a check); `status` a `Status` code: OK,
    NON_FINITE, NOT_CONVERGED, or TRUNCATED (truncation above the accuracy criterion).
    """

    coefficients: Float[Array, "... 2 blades K"]
    residual: Float[Array, "..."]
    iterations: Int[Array, "..."]
    status: Int[Array, "..."]
    truncation: Float[Array, "..."]


def _sample_times(system: BladedDiskSystem, n: int) -> Array:
    return 2.0 * jnp.pi * jnp.arange(n) / n / system.frequency


def _colours(n_blades: int) -> np.ndarray:
    """A colouring of the blades in which blades up to two apart differ (cyclic): then one jvp per
    colour gives every blade's derivative with respect to itself and its two neighbours."""
    if n_blades <= 3:
        return np.arange(n_blades)
    n_colours = next(c for c in range(3, n_blades + 1) if n_blades % c == 0)
    return np.arange(n_blades) % n_colours


def _march(system: BladedDiskSystem, d_coef: Array, hb: HarmonicBalance) -> Array:
    """Slider states w(t_j) (m), shape (M, N), along the last of `slider_periods` periods.

    d_coef (N, K): coefficients of d_i = x_b,i − x_b,i+1. RK4 on ẇ from the shroud law itself
    (`shroud_law.force`, the rate ẇ), with d and ḋ synthesised at every stage time.
    """
    m, s = hb.samples_per_period, hb.slider_substeps
    fine = 2 * m * s  # step ends and midpoints
    d = synthesize(d_coef, fine)
    v = synthesize(derivative(d_coef, system.frequency), fine)
    h = 2.0 * jnp.pi / system.frequency / (m * s)

    def stage(i):  # (M, S, N) inputs of the stages at step start, middle, end
        idx = (2 * np.arange(m * s) + i) % fine
        return d[idx].reshape(m, s, -1), v[idx].reshape(m, s, -1)

    (d0, v0), (d1, v1), (d2, v2) = stage(0), stage(1), stage(2)

    def rate(dd, vv, w):
        return system.shroud_law.force(dd, vv, w, system.shroud_stiffness,
                                       system.shroud_limit)[1]

    def substep(w, x):
        a0, b0, a1, b1, a2, b2 = x
        k1 = rate(a0, b0, w)
        k2 = rate(a1, b1, w + 0.5 * h * k1)
        k3 = rate(a1, b1, w + 0.5 * h * k2)
        k4 = rate(a2, b2, w + h * k3)
        return w + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4), None

    def interval(w, x):
        w_end, _ = jax.lax.scan(substep, w, x)
        return w_end, w

    xs = (d0, v0, d1, v1, d2, v2)  # scanned over the M intervals, then their S substeps
    w = jnp.zeros(d_coef.shape[0], d_coef.dtype)
    for _ in range(hb.slider_periods - 1):
        w, _ = jax.lax.scan(interval, w, xs)
    _, ws = jax.lax.scan(interval, w, xs)
    return ws


def _states(system, c, w, m):
    """States y(t_j), shape (M, 5, N), from coefficients c (2, N, K) and slider states w (M, N)."""
    x = synthesize(c, m)
    v = synthesize(derivative(c, system.frequency), m)
    return jnp.concatenate([x, v, w[:, None, :]], axis=1)


def _masses(system):
    return jnp.stack([system.tenon_mass, system.blade_mass])[:, None, None]


def _acceleration(system):
    return lambda t, y: equations_of_motion(t, y, system)[2:4]


def residual(system: BladedDiskSystem, c: Float[Array, "2 blades K"],
             hb: HarmonicBalance) -> Float[Array, "2 blades K"]:
    """The harmonic balance residual R(c) (N): projected inertia minus projected forces."""
    m = hb.samples_per_period
    h = (c.shape[-1] - 1) // 2
    ts = _sample_times(system, m)
    w = _march(system, c[1] - jnp.roll(c[1], -1, axis=0), hb)
    acc = jax.vmap(_acceleration(system))(ts, _states(system, c, w, m))
    inertia = derivative(derivative(c, system.frequency), system.frequency)
    return _masses(system) * (inertia - project(acc, h))


def _residual_and_jacobian(system, c, hb):
    """R(c) (2, N, K) and the Jacobian's blocks (N, 3, 2K, 2K) for neighbours −1, 0, +1."""
    m = hb.samples_per_period
    n, k = c.shape[1], c.shape[2]
    h = (k - 1) // 2
    ts = _sample_times(system, m)
    omega = system.frequency

    # Slider march and its derivative with respect to each coefficient of d (all sliders at once:
    # w_i depends on d_i alone, by the shroud law's contract).
    d_coef = c[1] - jnp.roll(c[1], -1, axis=0)
    w, march_jvp = jax.linearize(lambda dc: _march(system, dc, hb), d_coef)
    eye = jnp.eye(k, dtype=c.dtype)
    dw = jax.vmap(march_jvp)(jnp.broadcast_to(eye[:, None, :], (k, n, k)))  # (K, M, N)

    # Pointwise derivatives of the accelerations, one jvp per (state row, colour).
    colours = _colours(n)
    n_col = int(colours.max()) + 1
    tangents = np.zeros((5, n_col, 5, n))
    for r in range(5):
        for q in range(n_col):
            tangents[r, q, r] = colours == q
    tangents = jnp.asarray(tangents.reshape(5 * n_col, 5, n), c.dtype)
    ys = _states(system, c, w, m)
    accel = _acceleration(system)

    def at_sample(t, y):
        f = lambda yy: accel(t, yy)  # noqa: E731
        a, lin = jax.linearize(f, y)
        return a, jax.vmap(lin)(tangents)

    acc, da = jax.vmap(at_sample)(ts, ys)  # (M, 2, N), (M, 5·colours, 2, N)
    da = da.reshape(m, 5, n_col, 2, n)
    blades = np.arange(n)
    offsets = (-1, 0, 1)
    # sel[j, out, i, in, o] = ∂a_out,i(t_j)/∂y_in,(i+o)
    sel = jnp.stack([da[:, :, colours[(blades + o) % n], :, blades] for o in offsets], axis=-1)
    sel = jnp.moveaxis(sel, 0, 1)  # after fancy indexing: (N, M, 5, 2, 3) -> (M, N, 5, 2, 3)
    sel = jnp.transpose(sel, (0, 3, 1, 2, 4))  # (M, 2 out, N, 5 in, 3)
    if n == 2:  # both neighbours are the other blade: count its derivative once
        sel = sel.at[..., 2].set(0.0)

    # Projected blocks of the pointwise part: displacement rows directly, velocity rows times D.
    bx = product_block(sel[:, :, :, 0:2], h)  # (2, N, 2, 3, K, K)
    bv = product_block(sel[:, :, :, 2:4], h)
    dmat = derivative_matrix(h, omega).astype(c.dtype)  # v coefficients = dmat @ x coefficients
    blocks = bx + bv @ dmat

    # Memory: a_out,i depends on w_{i−1} (+P_{i−1}) and w_i (−P_i); w_j on x_b,j − x_b,j+1.
    aw = sel[:, :, :, 4]  # (M, 2, N, 3): ∂a_out,i/∂w_{i+o}
    dw_prev = jnp.roll(dw, 1, axis=2)  # dw of slider i−1 at blade i: (K, M, N)
    dw_own = dw
    g_prev = aw[..., 0][None] * dw_prev[:, :, None, :]  # (K, M, 2, N)
    g_own = aw[..., 1][None] * dw_own[:, :, None, :]
    mem = jnp.stack([g_prev, g_own - g_prev, -g_own], axis=-1)  # targets x_b,i−1 / i / i+1
    mem = project(jnp.moveaxis(mem, 0, -1), h)  # (M, 2, N, 3, Kin) -> (2, N, 3, Kin, Kout)
    mem = jnp.swapaxes(mem, -1, -2)  # (2, N, 3, Kout, Kin)
    blocks = blocks.at[:, :, 1].add(mem)  # only the x_b columns

    masses = _masses(system)[..., None, None]  # (2, 1, 1, 1, 1)
    jac = -masses[:, :, None] * blocks  # (2 out, N, 2 in, 3, K, K)
    inertia = -(jnp.concatenate([jnp.zeros(1), jnp.arange(1, h + 1), jnp.arange(1, h + 1)])
                * omega) ** 2
    mvec = jnp.stack([system.tenon_mass, system.blade_mass])
    own = (jnp.eye(2) * mvec[:, None])[:, None, :, None, None] * jnp.diag(inertia)
    jac = jac.at[:, :, :, 1].add(own)
    jac = jnp.transpose(jac, (1, 3, 0, 4, 2, 5)).reshape(n, 3, 2 * k, 2 * k)

    res = masses[..., 0, 0] * (derivative(derivative(c, omega), omega) - project(acc, h))
    return res, jac


def _relaxed(system: BladedDiskSystem, factor: float) -> BladedDiskSystem:
    """The system with every regularised contact law `factor` times smoother: slip velocities
    (the tenon law's, a shroud law's) × factor, sharpness exponents (the Jenkins element's
    `exponent`, the memoryless law's `sharpness`) ÷ factor (not below 1). The exponent and
    the sharpness are static fields: the laws are replaced, not `tree_at`."""
    def smoother(law):
        names = {f.name for f in dataclasses.fields(law)}
        changes = {}
        if "slip_velocity" in names:
            changes["slip_velocity"] = law.slip_velocity * factor
        for name in ("exponent", "sharpness"):
            if name in names:
                changes[name] = max(float(getattr(law, name)) / factor, 1.0)
        return dataclasses.replace(law, **changes) if changes else law

    return dataclasses.replace(system, tenon_law=smoother(system.tenon_law),
                               shroud_law=smoother(system.shroud_law))


def _newton(system, c0, hb, tolerance, max_iterations):
    """Damped Newton from c0; returns (c, max|R|/f0, residual evaluations). vmappable.

    Each iteration evaluates R and the Jacobian at a trial point c + α·Δ. The trial is accepted
    if it lowers the RMS residual (Armijo, the norm Newton's step descends), or once α has reached
    1/64 (to leave a plateau); on acceptance Δ is the new Newton step and α = 1, otherwise α is
    halved. It stops when max|R| ≤ tolerance·f0 or after `max_iterations` evaluations.
    """
    dtype = c0.dtype
    scale = jnp.where(system.force_amplitude > 0, system.force_amplitude, 1.0)

    def norms(res):
        return jnp.max(jnp.abs(res)) / scale, jnp.sqrt(jnp.mean(res**2)) / scale

    res0, jac0 = _residual_and_jacobian(system, c0, hb)
    top0, rms0 = norms(res0)
    init = dict(c=c0, top=top0, rms=rms0, step=_block_solve(jac0, -res0),
                alpha=jnp.ones((), dtype), it=jnp.ones((), jnp.int32), done=top0 <= tolerance)

    def cond(s):
        return ~s["done"] & (s["it"] < max_iterations)

    def body(s):
        trial = s["c"] + s["alpha"] * s["step"]
        res, jac = _residual_and_jacobian(system, trial, hb)
        top, rms = norms(res)
        accept = (rms < (1.0 - 1e-4 * s["alpha"]) * s["rms"]) | (s["alpha"] <= 1.0 / 64)
        accept = accept & jnp.isfinite(rms)
        new_step = _block_solve(jac, -res)
        pick = lambda a, b: jnp.where(accept, a, b)  # noqa: E731
        return dict(c=pick(trial, s["c"]), top=pick(top, s["top"]), rms=pick(rms, s["rms"]),
                    step=pick(new_step, s["step"]),
                    alpha=pick(jnp.ones((), dtype), 0.5 * s["alpha"]), it=s["it"] + 1,
                    done=accept & (top <= tolerance))

    out = jax.lax.while_loop(cond, body, init)
    return out["c"], out["top"], out["it"]


def _implicit(hb: HarmonicBalance):
    """c ↦ c at a root of R(·; system), differentiable in `system` by the implicit function
    theorem: ċ = −J⁻¹·(∂R/∂system)·ṡystem, with J the structured Jacobian at the root and the
    cyclic block solve, so that no derivative ever passes through the Newton loop (whose
    iterates carry no tangent: `solve_periodic` stops their gradients)."""

    @jax.custom_jvp
    def at_root(system, c):
        return c

    @at_root.defjvp
    def at_root_jvp(primals, tangents):
        system, c = primals
        system_dot, _ = tangents  # the root does not depend on where Newton started
        _, r_dot = jax.jvp(lambda s: residual(s, c, hb), (system,), (system_dot,))
        _, jac = _residual_and_jacobian(system, c, hb)
        return c, _block_solve(jac, -r_dot)

    return at_root


def _block_solve(jac, rhs):
    """Δ (2, N, K) with J·Δ = rhs (2, N, K), J the cyclic blocks (N, 3, 2K, 2K)."""
    n, k = rhs.shape[1], rhs.shape[2]
    flat = jnp.transpose(rhs, (1, 0, 2)).reshape(n, 2 * k)
    step = cyclic_block_solve(jac[:, 0], jac[:, 1], jac[:, 2], flat)
    return jnp.transpose(step.reshape(n, 2, k), (1, 0, 2))


def truncation_estimate(c: Float[Array, "2 blades K"], c_check: Float[Array, "2 blades Kc"],
                        claimed: int, samples: int) -> Float[Array, ""]:
    # c_check: the check's coefficients (any number of harmonics)
    """The worst difference between a solution and its check in what the result claims, in the
    accuracy criterion's units (dimensionless: > 1 fails): |A_k − A_k,check| / max(10⁻³·A_k,
    10⁻⁵·A_1) over the trunks and k = 1 … `claimed` (A the trunk harmonic amplitudes, m), and
    |a − a_check| / (10⁻³·a) of every trunk's amplitude a = (max − min)/2 of its orbit
    synthesised at `samples` points a period."""
    a = amplitudes(c[1], claimed)
    a_check = amplitudes(c_check[1], claimed)
    allowance = jnp.maximum(1e-3 * a, 1e-5 * a[:, :1])
    orbit, orbit_check = synthesize(c[1], samples), synthesize(c_check[1], samples)
    amp = 0.5 * (orbit.max(axis=0) - orbit.min(axis=0))
    amp_check = 0.5 * (orbit_check.max(axis=0) - orbit_check.min(axis=0))
    return jnp.maximum(jnp.max(jnp.abs(a - a_check) / allowance),
                       jnp.max(jnp.abs(amp - amp_check) / (1e-3 * amp)))


def check_harmonics(hb) -> int:
    """H_c, the harmonics of the truncation check's solve: ⌊check_fraction · H⌋, at least 1."""
    return max(1, int(hb.check_fraction * hb.harmonics))


def _continued(system, c, hb, warm):
    """Newton through `hb.continuation` (none if `warm`) and then on the system's own laws,
    with `hb.max_iterations` per level; returns (c, max|R|/f0 of the last level, evaluations
    of all levels)."""
    total = jnp.zeros((), jnp.int32)
    for factor in () if warm else hb.continuation:
        c, _, it = _newton(_relaxed(system, factor), c, hb, CONTINUATION_TOLERANCE,
                           hb.max_iterations)
        total = total + it
    c, top, it = _newton(system, c, hb, hb.tolerance, hb.max_iterations)
    return c, top, total + it


def solve_periodic(system: BladedDiskSystem, hb: HarmonicBalance,
                   initial: Float[Array, "2 blades K"] | None = None) -> PeriodicSolution:
    """The periodic steady state of one case (vmappable over `system`), MODEL.md §6.

    Newton starts from c = 0, whose first step is the linear solution (tenon stuck in the
    viscous part of its regularised friction, gaps open, shroud sliders stuck). With the sharp
    default laws Newton from there wanders: it is first solved with every contact law
    regularised `continuation` times more smoothly (`_relaxed`; to `CONTINUATION_TOLERANCE`),
    each solution starting the next, down to the disk's own laws. Only the last solve, with
    the disk's own laws, decides convergence.

    With `initial` (coefficients (2, N, K) in m, e.g. the `coefficients` of the same seed's
    uncracked disk) Newton starts there, on the disk's own laws, without continuation.

    **Truncation check** (`hb.truncation_check`): the case is solved a second time, from
    c = 0 through the same continuation, with H_c = ⌊`check_fraction`·H⌋ harmonics
    (`check_harmonics`; a start from the truncated H solution does not converge at the default
    laws: measured, docs/harmonic_balance.md). The difference of the two solutions in what the
    result claims (every trunk's 1x…`claimed`x and amplitude) over the accuracy
    criterion's allowance (`truncation_estimate`) estimates the truncation error of the H
    solution (from above while the error falls with H; validated against the true error in
    docs/harmonic_balance.md). Above 1, or if the check's solve does
    not converge, the case gets `Status.TRUNCATED`: its numbers are not within the
    criterion, and a sweep reports it as a failed case. Its evaluations are counted in
    `iterations`; the returned coefficients are the H solution's.

    **Derivatives:** the coefficients are differentiable (forward mode: `jax.jvp`,
    `jax.jacfwd`) with respect to every array of `system`, by the implicit function theorem
    at the converged root (`_implicit`); `residual`, `iterations`, `status` and `truncation`
    carry no derivative. Derivatives of a case that is not converged are meaningless, as its
    numbers are.
    """
    float64_solve("solve_periodic")  # a Python check: also when traced inside a batch
    instance("system", system, BladedDiskSystem, "a BladedDiskSystem (bladejax.assemble)")
    instance("hb", hb, HarmonicBalance, "a bladejax.HarmonicBalance")
    n, k = system.n_blades, n_coefficients(hb.harmonics)
    if initial is not None and not is_traced(initial) and np.shape(initial) != (2, n, k):
        raise ValueError(f"initial has shape {np.shape(initial)}: allowed (2, {n}, {k}) "
                         f"(x_t and x_b, blades, the {k} coefficients of {hb.harmonics} "
                         "harmonics) or None.")
    fixed = jax.lax.stop_gradient(system)  # Newton's iterates carry no tangent
    warm = initial is not None
    c = (jnp.asarray(initial, system.blade_stiffness.dtype) if warm
         else jnp.zeros((2, n, k), system.blade_stiffness.dtype))
    c = jax.lax.stop_gradient(c)
    c, top, total = _continued(fixed, c, hb, warm)
    finite = jnp.all(jnp.isfinite(c)) & jnp.isfinite(top)
    converged = top <= hb.tolerance
    status = jnp.where(finite, jnp.where(converged, Status.OK, Status.NOT_CONVERGED),
                       Status.NON_FINITE)
    estimate = jnp.zeros((), c.dtype)
    if hb.truncation_check:
        low = dataclasses.replace(hb, harmonics=check_harmonics(hb), truncation_check=False)
        c_low = jnp.zeros((2, n, n_coefficients(low.harmonics)), c.dtype)
        c_low, top_low, it = _continued(fixed, c_low, low, warm)
        total = total + it
        estimate = jnp.where(top_low <= hb.tolerance, truncation_estimate(
            c, c_low, hb.claimed, hb.samples_per_period), jnp.inf)
        estimate = jnp.where(jnp.isnan(estimate), jnp.inf, estimate)
        status = jnp.where((status == Status.OK) & ~(estimate <= 1.0), Status.TRUNCATED, status)
    c = _implicit(hb)(system, c)
    return PeriodicSolution(coefficients=c, residual=top, iterations=total,
                            status=status.astype(jnp.int32), truncation=estimate)


class PeriodicSensitivities(eqx.Module):
    """Trunk harmonics of one case and their derivatives through the converged harmonic
    balance solution (implicit function theorem; `periodic_sensitivities`).

    `harmonics` (m), shape (N, 5): every trunk's 1x…5x amplitude of x_b; `d_depth` (m/m) and
    `d_location` (m/m), shape (N, 5): their derivatives with respect to the crack depth a and
    the crack's distance from the tip l_c; `d_stiffness` (m/(N/m)), shape (N, 5, N):
    ∂A_i,k / ∂k_j, k_j the mistuned (rotating) stiffness of trunk j with the crack's
    flexibility ΔC held fixed (the cracked trunk's open stiffness is 1/(1/k_j + ΔC));
    `solution` the `PeriodicSolution` (its status decides whether any of it may be used).
    """

    harmonics: Float[Array, "blades 5"]
    d_depth: Float[Array, "blades 5"]
    d_location: Float[Array, "blades 5"]
    d_stiffness: Float[Array, "blades 5 blades"]
    solution: PeriodicSolution


def _with_stiffness(system: BladedDiskSystem, stiffness: Array) -> BladedDiskSystem:
    """The system with trunk stiffnesses `stiffness` (N/m) and each trunk's crack flexibility
    ΔC = 1/k_open − 1/k (m/N; exactly 0 on an intact trunk) kept."""
    flexibility = 1.0 / system.open_stiffness - 1.0 / system.blade_stiffness
    return dataclasses.replace(system, blade_stiffness=stiffness,
                               open_stiffness=1.0 / (1.0 / stiffness + flexibility))


@eqx.filter_jit
def _sensitivities(disk, blade, depth, location, seed, hb):
    k0 = _assemble(disk, Crack(blade=blade, depth=depth, location=location), seed).blade_stiffness

    def features(depth, location, stiffness):
        system = _assemble(disk, Crack(blade=blade, depth=depth, location=location), seed)
        solution = solve_periodic(_with_stiffness(system, stiffness), hb)
        return amplitudes(solution.coefficients[1], CHECKED_HARMONICS), solution

    (d_a, d_l, d_k), solution = jax.jacfwd(features, argnums=(0, 1, 2), has_aux=True)(
        depth, location, k0)
    return PeriodicSensitivities(
        harmonics=amplitudes(solution.coefficients[1], CHECKED_HARMONICS), d_depth=d_a,
        d_location=d_l, d_stiffness=d_k, solution=solution)


def periodic_sensitivities(disk: Disk, crack: Crack, seed: int = 0,
                           solver: HarmonicBalance | None = None) -> PeriodicSensitivities:
    """Every trunk's 1x…5x amplitude (m) of the periodic steady state and its derivatives with
    respect to the crack depth, the crack location and the trunk stiffnesses (MODEL.md §2–3, §6).

    One harmonic balance solve (`solver`, default `HarmonicBalance()`) and one tangent solve
    per parameter (N + 2 of them, sharing the structured Jacobian at the root): forward-mode
    implicit differentiation of `solve_periodic`, never through the Newton loop. Check
    `result.solution.status` (`Status.OK`) before using any number.

    **Arguments:** `disk` a Disk; `crack` a Crack (depth in [0, H) m, location in [0, L] m);
    `seed` the mistuning seed (integer in [0, 2**63)); `solver` a HarmonicBalance or None.

    **Returns:** a `PeriodicSensitivities`.
    """
    float64_solve("periodic_sensitivities")
    instance("disk", disk, Disk, "a bladejax.Disk")
    one_disk("periodic_sensitivities", disk)
    instance("crack", crack, Crack, "a bladejax.Crack")
    crack.validate(disk).check_one("periodic_sensitivities")
    check_seed("seed", seed)
    hb = HarmonicBalance() if solver is None else solver
    instance("solver", hb, HarmonicBalance, "None or a bladejax.HarmonicBalance")
    # A lower bound: jacfwd's N + 2 tangents hold more.
    fits_in_memory("periodic_sensitivities", hb.working_bytes(disk.n_blades),
                   f"a harmonic balance of {disk.n_blades} blades, {hb.harmonics} harmonics, "
                   f"{hb.samples_per_period} samples per period")
    dtype = jnp.result_type(float)
    return _sensitivities(disk, int(crack.blade), jnp.asarray(crack.depth, dtype),
                          jnp.asarray(crack.location, dtype), jnp.asarray(seed), hb)


def periodic_window(solution: PeriodicSolution, sample_phases: Float[Array, " time"]
                    ) -> Float[Array, "time 2 blades"]:
    """x_t and x_b (m) of a periodic solution at phases θ = ωt (rad) of the window's times."""
    c = solution.coefficients
    h = (c.shape[-1] - 1) // 2
    kth = jnp.arange(1, h + 1) * sample_phases[:, None]
    basis = jnp.concatenate([jnp.ones_like(sample_phases)[:, None], jnp.cos(kth), jnp.sin(kth)],
                            axis=1)  # (time, K)
    return jnp.einsum("tk,rnk->trn", basis, c)
