"""The periodic orbit by an accelerated period map: `PeriodicIMEX` (issue 24).

The forcing repeats every excitation period T, so the steady state is a fixed point of the
period map Φ: y ↦ (the state after one period of the IMEX integration from y at t = 0). Plain
time integration iterates Φ and waits for its slowest multipliers (|μ| ≈ 0.7–0.8 on the
standard crack: ~45 periods to reach the window's tolerance); Anderson acceleration (type II,
memory m, Walker & Ni, SIAM J. Numer. Anal. 49 (2011) 1715–1735) extrapolates from the last m
iterates and needs ~15 (benchmarks/steady_state.py, docs/solving.md).

Per case (one lane of a vmapped batch, each with its own mask):

1. Start: from rest, the steady state of the equations linearised at rest (tenons stuck, gaps
   open: per blade a 5×5 complex solve, the Jacobian averaged over the period for the breathing
   stiffness); exact for the linear disk. A given `y0` (a warm start) is used as it is.
2. Iterate y_k ↦ Φ(y_k) at the window's tolerance, every period saving the window's samples.
   The residual r_k = max over state rows of max|Φ(y_k) − y_k| / max|Φ(y_k)| (each row
   relative to its own size; the shroud slider's w relative to the trunk's x_b where that
   is larger: w is a displacement at the shroud). Anderson's least squares (constrained form, the coefficients sum
   to one; Gram matrix regularised) gives y_{k+1}; when the residual grows tenfold over the
   best so far, the history is dropped (restart).
   The noise guard: when Anderson has not halved r for `stall_periods` (5) iterations while
   r is above the stop tolerance but within reach of the step control's noise (r ≤ 30 rtol),
   the map's noise is above the tolerance; the case's rtol and atol are tightened tenfold
   (at most `max_tightenings`, 2, times) and Anderson starts again without its history.
   Engine order 2 of the Table 1 disk needs it: its map's noise at rtol 3e-4 is r ≈ 2e-3.
3. Stop when r_k ≤ `tolerance` (3e-5): the map has converged to an orbit, which step 4 checks.
4. The check: `check_periods` (2) plain periods y ↦ Φ(y) from there, each saving its window.
   The features the accuracy criterion judges (every trunk's 1x–5x and amplitude) of each
   window against the previous one's, in units of their allowance (max(0.1 % of |X_k|, 1e-5
   of the blade's 1x); 0.1 % of the amplitude: the criterion of benchmarks/_steady_cases.py):
   for a map contracting by ρ the last window is within ρ/(1 − ρ) × that change of the orbit's.
   The case is `Status.OK` when this distance is ≤ `certificate` (0.5) of the allowance on
   every feature; until then the plain periods go on (within the budget). The last plain
   period is the window, repeated to `window_periods` periods for the features and sensors.
   ρ̂ is the spectral radius of the map's secant (Ritz) estimate on the span of the last
   Anderson iterates' differences, taken at the last iteration whose residual was above ten
   times the tolerance and above rtol (below that the differences are the step control's
   noise); where it was never measured (the start was within ten tolerances)
   `assumed_contraction` stands in.
   Why the features and not the state: the state bound r/(1 − ρ̂) ≤ 0.5 × 1e-3 (the rule until
   2026-12-20) holds the 1x to its 0.1 % but not the small harmonics to their 1e-5 of the 1x
   (a random draw came out at 1.09 of the allowance, status 0), and a state bound strict enough
   for them, ~5e-6, is below the map's noise floor (below).
5. Growth (`Status.GROWING`): in a plain period the features moved by more than their
   allowance and by more than twice as much as in the first plain period, or the residual
   rose above ten stop tolerances: the orbit found does not hold (no steady state, an
   unstable orbit). Out of budget with the measured ρ̂ ≥ `EXPANDING` (3: the map expands)
   is the same status. Otherwise a case
   out of budget, or with ρ̂ ≥ 1 at the check, is `Status.NOT_CERTIFIED`. Growth slower than
   the features' noise within the check (an unstable orbit found far below the allowance) is
   not seen, nor a second, coexisting stable orbit.

The noise floor of Φ at the default rtol 3e-4 (the step-size control's accept/reject decisions
change with y): r ≈ 1.5e-6 on x_b, 4e-6 on x_t, 1e-5 on the velocities, up to 8e-5 on the
shroud slider (measured on the standard crack over 30 plain periods past convergence,
docs/solving.md); the residual of a plain period past the stop is 1e-5–4e-5 (so its rise
alone is no growth). The features' change from one plain period to the next at that floor is
0.1–0.3 of their allowance (standard crack: 0.41, 0.18 then 0.14 after the stop).
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._model._dynamics import equations_of_motion
from ._cyclic import solve
from ._features import N_HARMONICS, amplitude, harmonics
from ._integrators import IMPLICIT_SLIDER, NEWTON_ITERATIONS, integrate_stats
from .._status import Status
from .._config import register
from ._steady import AbstractTimeIntegrator, Window, stepper_bytes
from .._validate import boolean, host_bool, host_float, host_int, integer, real

#: The features' relative allowance (0.1 % of 1x and of the amplitude, docs/regularisation.md):
#: the certificate's distance bound is a fraction of it.
ALLOWANCE = 1e-3
#: The allowance of the small harmonics (2x–5x), relative to the blade's 1x.
SMALL_HARMONICS = 1e-5
#: How far above rtol the period map's noise may reach (its residual, relative): measured
#: 2e-3–5e-3 at rtol 3e-4 on engine order 2 (~10 rtol), 1e-6–1e-5 on engine order 1.
NOISE_REACH = 30.0
#: The measured ρ̂ from which a case out of budget is taken to have no attracting orbit
#: (`Status.GROWING`). Not 1: ρ̂ is a secant estimate from iterates still 5–50 % off the
#: orbit there, and on the memoryless shroud law's periodic case (1.3 mm / 65 mm, 12
#: periods) it read 0.80–2.41 by machine and device count (2.41 in a process on two devices
#: of the AMD EPYC VM, 0.83 on one); its non-periodic case (1.8 mm / 80 mm) read 2.2–23.9
#: (2026-12-20 to 2026-12-25). A false `GROWING` says "no steady state" of a case that has
#: one, so the line is drawn above every periodic reading: a non-periodic case below it is
#: `Status.NOT_CERTIFIED`, flagged all the same.
EXPANDING = 3.0


def window_numbers(window):
    """The features the certificate checks, of one period's window (spp, 2, N) of [x_t, x_b]
    (m): every trunk's 1x … 5x and amplitude, (N, 6) (m)."""
    trunk = window[:, 1]
    return jnp.concatenate([harmonics(trunk, 1), amplitude(trunk)[:, None]], axis=-1)


def allowance(numbers):
    """The accuracy allowance (m) of `window_numbers` (N, 6): max(0.1 % of |X_k|, 1e-5 of the
    blade's 1x) for 1x … 5x, 0.1 % of the amplitude (benchmarks/_steady_cases.py
    `allowance_ratio`, the criterion of issue 24); floored away from 0 (a blade at rest)."""
    h, amp = numbers[:, :N_HARMONICS], numbers[:, N_HARMONICS:]
    allow = jnp.concatenate([jnp.maximum(ALLOWANCE * h, SMALL_HARMONICS * h[:, :1]),
                             ALLOWANCE * amp], axis=-1)
    return jnp.maximum(allow, 1e-300)


def linear_start(system, period: float):
    """The T-periodic steady state at t = 0 of the equations of motion linearised at rest, per
    blade (the 5×5 diagonal block of the Jacobian, averaged over 8 instants of the period, so a
    breathing crack enters at its mean stiffness; the neighbours' coupling is left out): (5, N).
    Exact for the linear disk (no friction, gaps open, no shroud, no crack)."""
    n = system.n_blades
    zero = jnp.zeros((5, n), system.blade_stiffness.dtype)
    times = jnp.arange(8) * (period / 8)

    def block(t):  # ∂f_r/∂y_s per blade, (N, 5, 5): one jvp per state row s, all blades at once
        cols = [jax.jvp(lambda y: equations_of_motion(t, y, system), (zero,),
                        (zero.at[s].set(1.0),))[1] for s in range(5)]
        return jnp.moveaxis(jnp.stack(cols, axis=-1), 1, 0)  # (N, r, s)

    a = jnp.mean(jax.vmap(block)(times), axis=0)
    omega = 2 * np.pi / period
    # The forcing at rest is Re(F e^{iωt}): f(0) = Re F, f(T/4) = −Im F.
    f = (equations_of_motion(0.0, zero, system)
         - 1j * equations_of_motion(period / 4, zero, system)).T  # (N, 5)
    lhs = 1j * omega * jnp.eye(5) - a
    # XLA's own elimination, not jnp.linalg.solve: jaxlib's batched LAPACK kernel hangs a
    # chunk split over every CPU device once the batch (lanes × blades) is large enough for it
    # to use the shared thread pool (256 cases on 2 devices did, 32 did not; `_cyclic`).
    return jnp.real(jax.vmap(solve)(lhs, f[..., None])[..., 0]).T


def _spectral_radius(h):
    """‖H^32‖_F^(1/32) by five normalised squarings: the spectral radius of H, from above
    (within a factor ≤ (√m·κ)^(1/32) of it), with plain matrix products (no eig)."""
    log_c = jnp.zeros((), h.dtype)
    p = h
    for _ in range(5):
        nrm = jnp.maximum(jnp.linalg.norm(p), 1e-300)
        p = p / nrm
        log_c = 2.0 * (log_c + jnp.log(nrm))
        p = p @ p
    nrm = jnp.maximum(jnp.linalg.norm(p), 1e-300)
    return jnp.exp((log_c + jnp.log(nrm)) / 32.0)


@register
class PeriodicIMEX(AbstractTimeIntegrator):
    """The periodic steady state by the Anderson-accelerated period map of the IMEX integrator
    (`_periodic.py`), as `SolveOptions(solver=bladejax.PeriodicIMEX())` (not yet the default,
    docs/solving.md).

    `SolveOptions.transient_periods` is the budget of periods (Anderson iterations and the
    check's plain periods, each one period of integration); the window is the last plain
    period, repeated to `window_periods` periods; `rtol` and `atol` are those of every period.

    **Arguments** (the three tolerances inputs of the compiled program, the others static):

    - `memory`: Anderson's history, iterates kept, in [1, 30]. Default 8.
    - `tolerance`: the period-map residual at which Anderson stops and the check begins, in
      (0, 1e-2]; above the map's noise floor (~1e-5 at rtol 3e-4). Default 3e-5.
    - `certificate`: fraction of each feature's allowance the check's implied distance must
      stay below for `Status.OK`, in (0, 10]. Default 0.5.
    - `check_periods`: plain periods after the stop before the check may certify, in [2, 10]
      (each costs one period of integration, ~2.6k steps on the standard crack). Default 2.
    - `assumed_contraction`: ρ where it could not be measured (the start was within ten
      tolerances), in [0, 1). Default 0.9.
    - `stall_periods`: Anderson iterations without halving the residual after which the map's
      noise is taken to be above `tolerance` and the case's rtol and atol are tightened
      tenfold (its history dropped), in [2, 50]. Default 5 (the standard crack halves it
      within 2).
    - `max_tightenings`: how many times a case's tolerances may be tightened, in [0, 4].
      Default 2 (rtol 3e-4 → 3e-5 → 3e-6).
    - `linear_start`: from rest, start from the steady state of the disk linearised at rest.
    - `newton_iterations`, `implicit_slider`: as `IMEX`'s.
    """

    memory: int = eqx.field(default=8, static=True, converter=host_int)
    tolerance: float = eqx.field(default=3e-5, converter=host_float)
    certificate: float = eqx.field(default=0.5, converter=host_float)
    assumed_contraction: float = eqx.field(default=0.9, converter=host_float)
    stall_periods: int = eqx.field(default=5, converter=host_int)
    max_tightenings: int = eqx.field(default=2, converter=host_int)
    check_periods: int = eqx.field(default=2, static=True, converter=host_int)
    linear_start: bool = eqx.field(default=True, static=True, converter=host_bool)
    newton_iterations: int = eqx.field(default=NEWTON_ITERATIONS, static=True,
                                       converter=host_int)
    implicit_slider: bool = eqx.field(default=IMPLICIT_SLIDER, static=True,
                                      converter=host_bool)

    def __check_init__(self):
        integer("PeriodicIMEX.memory", self.memory, low=1, high=30,
                why="each iterate kept is one more state in every lane's history")
        real("PeriodicIMEX.tolerance", self.tolerance, low=0.0, high=1e-2, low_open=True,
             why="the period-map residual of a window within the 0.1 % allowance is ~1e-4; "
                 "below ~1e-5 it is the step control's noise")
        real("PeriodicIMEX.certificate", self.certificate, low=0.0, high=10.0, low_open=True,
             why="a fraction of the 0.1 % accuracy allowance")
        real("PeriodicIMEX.assumed_contraction", self.assumed_contraction, low=0.0, high=1.0,
             high_open=True, why="a contraction factor per period")
        integer("PeriodicIMEX.stall_periods", self.stall_periods, low=2, high=50,
                why="iterations without progress before the tolerances are tightened")
        integer("PeriodicIMEX.max_tightenings", self.max_tightenings, low=0, high=4,
                why="each tightening is tenfold: 4 takes the default rtol 3e-4 to 3e-8")
        integer("PeriodicIMEX.check_periods", self.check_periods, low=2, high=10,
                why="two plain periods at least, to see the residual rise twice; each one is "
                    "one more period of integration per case")
        boolean("PeriodicIMEX.linear_start", self.linear_start)
        integer("PeriodicIMEX.newton_iterations", self.newton_iterations, low=1, high=100,
                why="each iteration is one more copy of the Newton update in the program")
        boolean("PeriodicIMEX.implicit_slider", self.implicit_slider)

    def default_tolerances(self):
        return 3e-4, 3e-7  # the window tolerances of IMEX (docs/regularisation.md)

    def working_bytes(self, n_blades, options):
        # The stepper, the Anderson history (2 (m + 1) states) and one period's samples.
        return (stepper_bytes(n_blades) + 2 * (self.memory + 1) * 5 * n_blades * 8
                + 8 * 2 * options.samples_per_period * n_blades)

    def orbit(self, system, y0, period, options):
        """(one period of [x_t, x_b] at j·T/samples_per_period (spp, 2, N) (m), the state on
        the orbit at t = 0 (5, N), Status, accepted steps, the last period's residual,
        contraction ρ̂ (NaN if not measured), implied distance: the check's, in allowances ×
        1e-3, or r/(1 − ρ̂) where the check never ran; the rtol of the last period, after the
        noise guard's tightenings) of one case from `y0`; vmappable."""
        dtype = y0.dtype
        n = y0.size
        m = self.memory + 1
        spp = options.samples_per_period
        sample_phase = jnp.arange(spp, dtype=dtype) / spp
        rtol, atol = options.rtol, options.atol
        if self.linear_start:
            at_rest = jnp.all(y0 == 0)
            y0 = jnp.where(at_rest, linear_start(system, period).astype(dtype), y0)

        def tol_scale(tightened):  # the tolerances' scale after `tightened` tightenings
            return jnp.asarray(0.1, dtype) ** tightened

        def period_map(y, active, scale):
            span = jnp.where(active, period, 0.0).astype(dtype)
            sol = integrate_stats(
                system, y, 0.0, span, sample_phase * span, rtol=rtol * scale,
                atol=atol * scale,
                max_steps=options.max_steps, implicit_slider=self.implicit_slider,
                newton_iterations=self.newton_iterations, save_rows=(0, 1))
            return sol.y_final, sol.ys, sol.status, sol.num_accepted

        def sizes(g):  # (5,) each state row's size on the orbit
            size = jnp.max(jnp.abs(g), axis=1)
            # The slider state w is a displacement at the shroud: its error counts against
            # the trunk's displacement (a Jenkins slider that hardly slips has a tiny w whose
            # own relative noise, ~1e-4, would hide the orbit's convergence).
            size = size.at[4].set(jnp.maximum(size[4], size[1]))
            return jnp.maximum(size, atol)

        def residual(y, g):
            return jnp.max(jnp.max(jnp.abs(g - y), axis=1) / sizes(g))

        nan = jnp.full((), jnp.nan, dtype)
        n_blades = y0.shape[1]
        state = dict(
            k=jnp.zeros((), jnp.int32), y=y0, done=jnp.zeros((), bool),
            status=jnp.asarray(Status.OK, jnp.int32), steps=jnp.zeros((), jnp.int64),
            window=jnp.full((spp, 2, n_blades), jnp.nan, dtype), orbit=y0,
            r=nan, best=jnp.full((), jnp.inf, dtype), rho=nan,
            # The noise guard: the residual at the last halving, the iterations since, and
            # the tightenings so far (the tolerances' scale is 10^-tightened).
            halved=jnp.full((), jnp.inf, dtype), since=jnp.zeros((), jnp.int32),
            tightened=jnp.zeros((), jnp.int32), rho_stalled=nan,
            scale=jnp.ones((5, 1), dtype),
            ys=jnp.zeros((m, n), dtype), gs=jnp.zeros((m, n), dtype),
            valid=jnp.zeros((m,), bool), slot=jnp.zeros((), jnp.int32),
            # The check (step 4): plain periods integrated since the map converged (1 at the
            # converged iteration), the previous window's features, their change over the
            # first plain period (in allowances) and the certificate's ratio.
            plain=jnp.zeros((), jnp.int32), first=jnp.full((), jnp.inf, dtype),
            features=jnp.zeros((n_blades, N_HARMONICS + 1), dtype), q=nan)

        def cond(s):
            return ~s["done"]

        def body(s):
            active = ~s["done"]
            scale_now = tol_scale(s["tightened"])
            checking = s["plain"] > 0
            g, window, status, steps = period_map(s["y"], active, scale_now)
            r = residual(s["y"], g)
            failed = status != Status.OK
            # Anderson (step 2), used until the map converges; its history is left alone
            # during the check's plain periods.
            scale = jnp.where(s["k"] == 0, sizes(g)[:, None], s["scale"])
            restart = r > 10.0 * s["best"]
            valid = jnp.where(restart, jnp.zeros_like(s["valid"]), s["valid"])
            valid = valid.at[s["slot"]].set(True)
            ys = s["ys"].at[s["slot"]].set((s["y"] / scale).ravel())
            gs = s["gs"].at[s["slot"]].set((g / scale).ravel())
            fs = gs - ys
            both = valid[:, None] & valid[None, :]
            gram = jnp.where(both, fs @ fs.T, 0.0)
            lam = 1e-12 * jnp.max(jnp.diag(gram)) + 1e-300
            gram = gram + jnp.diag(jnp.where(valid, lam, 1.0))
            alpha = solve(gram, valid.astype(dtype)[:, None])[:, 0]  # (no LAPACK: `_cyclic`)
            alpha = alpha / jnp.sum(alpha)
            y_anderson = (alpha @ gs).reshape(g.shape) * scale
            # The map's secant on the span of the iterates' differences from the newest one.
            others = valid & (jnp.arange(m) != s["slot"])
            dy = jnp.where(others[:, None], ys - ys[s["slot"]], 0.0)
            dg = jnp.where(others[:, None], gs - gs[s["slot"]], 0.0)
            pair = others[:, None] & others[None, :]
            dyy = jnp.where(pair, dy @ dy.T, 0.0)
            lam_h = 1e-4 * jnp.max(jnp.diag(dyy)) + 1e-300
            h = solve(dyy + jnp.diag(jnp.where(others, lam_h, 1.0)),
                      jnp.where(pair, dy @ dg.T, 0.0)).T
            # Measured above ten stop tolerances and above rtol: below, the differences are
            # the step control's noise (a residual of 1e-6–4e-5 at rtol 3e-4), and a stop
            # tolerance set below it measured ρ̂ ≈ 14 from them. (After a tightening the
            # noise floor is lower by the same factor.)
            measured = ((jnp.sum(others) >= min(4, m - 1))
                        & (r > jnp.maximum(10.0 * self.tolerance, rtol) * scale_now)
                        & ~checking)
            rho = jnp.where(measured, _spectral_radius(h), s["rho"])
            # The check (step 4): the window's features against the previous plain period's,
            # each in units of its allowance, extrapolated by ρ̂/(1 − ρ̂) to the orbit.
            features = window_numbers(window)
            rho_c = jnp.where(jnp.isnan(rho), self.assumed_contraction, rho)
            change = jnp.max(jnp.abs(features - s["features"]) / allowance(features))
            q = jnp.where(rho_c < 1.0, rho_c / (1.0 - rho_c) * change, jnp.inf)
            plain = jnp.where(checking | (r <= self.tolerance), s["plain"] + 1, 0)
            checked = plain > self.check_periods  # check_periods plain periods since converged
            # Growth: the window's features moved by more than their allowance in a plain
            # period, and by more than twice as much as in the first one after the stop (a
            # contracting map moves them less and less, though not monotonically: its slowest
            # multipliers are complex pairs, and the change's noise is 0.1–0.3 of the
            # allowance), or the residual rose above ten stop tolerances (the residual's own
            # noise floor, 1e-5–4e-5, is near the stop tolerance, so a smaller rise of it is
            # no sign). ρ̂ ≥ 1 (no contraction measured) certifies nothing.
            contracting = rho_c < 1.0
            first = jnp.where(s["plain"] == 1, change, s["first"])
            growing = checked & (((change > 2.0 * first) & (change > 1.0))
                                 | (r > 10.0 * self.tolerance))
            certified = checked & contracting & (q <= self.certificate) & ~growing
            budget = s["k"] + 1 >= options.transient_periods
            over = s["steps"] + steps > options.max_steps
            stop = certified | growing | (checked & ~contracting) | failed | budget | over
            # Out of budget with the map's secant expanding (ρ̂ ≥ EXPANDING, measured): no
            # attracting orbit, e.g. a case with no T-periodic steady state.
            # Since a tightening ρ̂ is measured again; until it is, the one measured before
            # stands here (a case with no steady state stalls as a noisy one does, and its
            # map expands at every tolerance).
            rho_last = jnp.where(jnp.isnan(rho), s["rho_stalled"], rho)
            growing = growing | (budget & ~checked & (rho_last >= EXPANDING))
            # The noise guard: Anderson has not halved the residual for `stall_periods`
            # iterations while above the stop tolerance and within reach of the step
            # control's noise (r ≤ NOISE_REACH × rtol; farther off, a stall is the dynamics'
            # own: the memoryless shroud law's slow orbits, a case with no steady state).
            # The map's noise (the accept/reject decisions change with y) is then above the
            # tolerance (engine order 2 of the Table 1 disk: r ≈ 2e-3 at rtol 3e-4, against
            # 1e-6–1e-5 at engine order 1; at 3e-5 its map contracts cleanly): the case's
            # rtol and atol are tightened tenfold, and Anderson starts again from the newest
            # period's end, without its history (made of the noisier map).
            halving = r < 0.5 * s["halved"]
            near_noise = r <= NOISE_REACH * rtol * scale_now
            since = jnp.where(halving | ~near_noise, 0, s["since"] + 1)
            tighten = ((since >= self.stall_periods) & (plain == 0)
                       & (s["tightened"] < self.max_tightenings) & ~stop)
            take = lambda new, old: jnp.where(active, new, old)  # noqa: E731
            anderson = active & (plain == 0)
            keep = lambda new, old: jnp.where(anderson, new, old)  # noqa: E731
            finish = active & stop
            return dict(
                k=take(s["k"] + 1, s["k"]),
                y=take(jnp.where((plain > 0) | tighten, g, y_anderson), s["y"]),
                done=s["done"] | finish,
                status=jnp.where(finish, jnp.where(
                    failed, status, jnp.where(over, Status.MAX_STEPS, jnp.where(
                        growing, Status.GROWING, jnp.where(
                            certified, Status.OK, Status.NOT_CERTIFIED)))), s["status"]
                    ).astype(jnp.int32),
                steps=take(s["steps"] + steps, s["steps"]),
                window=jnp.where(active, window, s["window"]),
                orbit=take(s["y"], s["orbit"]),
                r=take(r, s["r"]),
                best=take(jnp.where(tighten, jnp.inf, jnp.minimum(s["best"], r)), s["best"]),
                halved=take(jnp.where(tighten, jnp.inf, jnp.where(halving, r, s["halved"])),
                            s["halved"]),
                since=take(jnp.where(tighten, 0, since), s["since"]),
                tightened=take(s["tightened"] + tighten, s["tightened"]),
                rho_stalled=take(jnp.where(tighten, rho, s["rho_stalled"]), s["rho_stalled"]),
                # (ρ̂ of the noisier map is dropped with its history.)
                rho=take(jnp.where(tighten, nan, rho), s["rho"]),
                scale=take(scale, s["scale"]),
                ys=keep(ys, s["ys"]), gs=keep(gs, s["gs"]),
                valid=keep(valid & ~tighten, s["valid"]),
                slot=keep((s["slot"] + 1) % m, s["slot"]),
                plain=take(plain, s["plain"]),
                first=take(first, s["first"]),
                features=take(features, s["features"]),
                q=take(jnp.where(checking, q, nan), s["q"]))

        if options.transient_periods < 1:
            raise ValueError("PeriodicIMEX needs transient_periods >= 1 (its iteration budget).")
        s = jax.lax.while_loop(cond, body, state)
        # The reported distance: the check's (the window's features from the orbit's, in
        # allowances, × the 0.1 % allowance: ≤ certificate × 1e-3 is certified); where the map
        # never converged, the state's r/(1 − ρ̂) (inf for ρ̂ ≥ 1).
        rho = jnp.where(jnp.isnan(s["rho"]), self.assumed_contraction, s["rho"])
        state_distance = jnp.where(rho < 1.0, s["r"] / (1.0 - rho), jnp.inf)
        distance = jnp.where(jnp.isnan(s["q"]), state_distance, s["q"] * ALLOWANCE)
        window_rtol = rtol * tol_scale(s["tightened"])
        return (s["window"], s["orbit"], s["status"], s["steps"], s["r"], s["rho"], distance,
                window_rtol)

    def window(self, system, y0, ts, period, options):
        """The orbit's period, repeated to the window's `ts` (a whole number of periods)."""
        window, orbit, status, steps, r, rho, distance, window_rtol = self.orbit(
            system, y0, period, options)
        repeats = -(-ts.shape[0] // window.shape[0])
        ys = jnp.tile(window, (repeats, 1, 1))[: ts.shape[0]]
        return Window(ys, status, steps, orbit, distance, r, rho, window_rtol)
