"""Forced-response curves through resonance by continuation of the harmonic balance (issue 26).

The branch is the set of roots of R(c; ω) = 0 (`_harmonic.residual`: the harmonic balance
residual of MODEL.md §6, N) in the unknowns c (Fourier coefficients, m) and the excitation
frequency ω (rad/s). It is traced by pseudo-arclength continuation in scaled coordinates
(ĉ = c/c_ref, ω̂ = ω/ω_ref): a tangent predictor, a Newton corrector on the bordered system

    [ J      R_ω ] [Δc]     [ R ]
    [ t_cᵀ   t_ω ] [Δω] = − [ g ],   g = t·(u − u_pred) (the hyperplane through the predictor),

solved by bordering with two cyclic block solves of the structured Jacobian J
(`_harmonic._residual_and_jacobian`; R_ω = ∂R/∂ω by one jvp), so it passes folds (J singular
only at the fold itself, the bordered matrix not). The Newton step is damped: one that raises
max|R| is halved and tried again. The step length follows the corrector's evaluation count.
Each point is solved at the disk's own laws from the previous point's predictor: no
continuation in the regularisation per point (only the first point, a plain `solve_periodic`,
has one).

Stability by Hill's method: the first-order linearisation ż = A(t) z of `equations_of_motion`
about the periodic state (all five state rows, the shroud sliders included) in the same Fourier
basis, (H_A − I ⊗ D) Q = λ Q, with H_A the Toeplitz ("multiply by A(t), project") blocks of
`_fourier.product_block`; of the 5N·K exponents the 5N whose eigenvectors' harmonic content is
centred nearest to zero are kept (the usual Hill filter), and the Floquet multipliers are
exp(λT). (Eliminating the velocity and slider rows at λ = 0 gives back the harmonic balance
Jacobian; the first-order form keeps the slider's memory as a state instead of marching it.)

Stability by the monodromy matrix (the default with tenon friction or a shroud spring, where
Hill's multipliers were measured wrong): ∂Φ/∂y(0) of one period of the library's IMEX
integration started on the point's orbit, by `jax.jacfwd` through the solve with its step
sequence held (`integrate_stats(tangents=True)`), at rtol `MONODROMY_RTOL`; its eigenvalues are
the multipliers. It costs one period with 5N tangents per point (57,810 steps for 12 blades at
the default laws and 200 Hz).
"""

import dataclasses
import math
import warnings

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .._model._disk import Crack, Disk, one_case
from .._model._dynamics import BladedDiskSystem, _assemble, equations_of_motion
from .._engine._solve import traced_disk, traced_values
from .._solvers._fourier import (derivative, derivative_matrix, n_coefficients, product_block,
                                 synthesize)
from .._solvers._harmonic import (HarmonicBalance, _block_solve, _march, _residual_and_jacobian,
                        residual, solve_periodic)
from .._solvers._integrators import integrate_stats
from .._status import Status
from .._validate import fits_in_memory, instance, integer, real

STOPS = ("range reached", "point budget", "corrector failure", "first point not converged",
         "left the range")
#: Unstable where the largest Floquet multiplier's modulus exceeds 1 + this: a stuck Jenkins
#: slider is neutral (multiplier 1 to rounding), which must not read as unstable.
STABILITY_MARGIN = 1e-6
#: The corrector halves a Newton step that raises max|R| at most this many times.
BACKTRACKS = 6
#: What `stability="hill"` warns of on a disk with tenon friction or a shroud spring.
HILL_WITH_FRICTION = (
    "frequency_response: Hill's Floquet multipliers (stability='hill') are validated on the "
    "gap laws alone, and with friction they were wrong: on the Table 1 disk at the SOFT laws "
    "(tenon_friction > 0, shroud_stiffness > 0; H = 5, M = 512) Hill gave 1.2-1.6 (unstable) "
    "where the monodromy matrix of one period gives at most 0.93 (docs/harmonic_balance.md). "
    "Treat `stable` and `multipliers` as unchecked here, or pass stability=True (the "
    "monodromy matrix on this disk).")
#: The monodromy matrix's integration tolerance (atol 1e-3 of it, m and m/s). Near a fold a
#: real multiplier near +1 is the sensitive one: at the folding curve's upper fold
#: (tests/test_response.py) the multipliers are off the RK4 monodromy's by 2.1e-2, 7.7e-3,
#: 1.5e-3, 5.4e-5 and 1.8e-6 at rtol 1e-5 … 1e-9 (1.0023, unstable, at 1e-6 where RK4 gives
#: 0.9943). At the default laws (12 blades, 200 Hz) rtol 1e-5 … 1e-9 give the same six
#: largest |μ| to 1e-5, as do central differences of the period map at rtol 1e-10; at rtol
#: 3e-4 a spurious 1.45–1.98 appears (benchmarks/LOG.md, 2026-12-25).
MONODROMY_RTOL = 1e-8
#: Its step budget per period (57,810 steps at rtol 1e-8 in that case).
MONODROMY_MAX_STEPS = 2_000_000


class Sweep(eqx.Module):
    """What the system is at excitation frequency ω (rad/s), the continuation's parameter.

    A frequency sweep (`follows_speed` False) changes ω alone: the rotating stiffness k_r
    stays that of the disk's own rpm. A speed sweep (True) sets ω = E0·Ω and re-assembles the
    system at Ω (k_r(Ω) = k_0 + ξ·m_b·Ω², the damping c_b = 2ζ√(k_r m_b), MODEL.md §2) at every
    point. One class for both, the kind and the disk's values arrays: frequency and speed
    sweeps of any disk of the same sizes and laws share one compiled corrector."""

    disk: Disk  # its values arrays (`traced_disk`)
    crack: Crack
    seed: Array
    follows_speed: Array  # bool, 0-d

    def rpm(self, omega):
        return jnp.where(self.follows_speed,
                         omega / self.disk.engine_order * 60.0 / (2.0 * math.pi), self.disk.rpm)

    def at(self, omega) -> BladedDiskSystem:
        disk = eqx.tree_at(lambda d: d.rpm, self.disk, self.rpm(omega))
        system = _assemble(disk, self.crack, self.seed)
        return eqx.tree_at(lambda s: s.frequency, system, jnp.asarray(omega))


def _lane_sweep(disk: Disk, crack: Crack, seed: int, follows_speed: bool) -> Sweep:
    """The `Sweep` of one curve: the disk's values, the crack and the seed as arrays."""
    dtype = jnp.result_type(float)
    return Sweep(disk=traced_disk(disk),
                 crack=Crack(blade=jnp.asarray(crack.blade),
                             depth=jnp.asarray(crack.depth, dtype),
                             location=jnp.asarray(crack.location, dtype)),
                 seed=jnp.asarray(seed), follows_speed=jnp.asarray(follows_speed))


def _has_friction(disk: Disk) -> bool:
    """Tenon friction or a shroud spring: where Hill's multipliers were measured wrong."""
    return bool(np.any(np.asarray(disk.tenon_friction) > 0)
                or np.any(np.asarray(disk.shroud_stiffness) > 0))


class FrequencyResponse(eqx.Module):
    """A forced-response curve: the points of one branch, in the order traced.

    Per point (leading axis `point`): `frequency` ω (rad/s) and `frequency_hz` (Hz) of the
    excitation; `rpm` the speed (rev/min; constant in a frequency sweep); `blade_1x` every
    trunk's complex 1x X (m; x_b ≈ Re(X e^{iωt})), `tenon_1x` the same of the tenons;
    `amplitude` every trunk's (max − min)/2 of the synthesised orbit (m); `arclength` the
    continuation parameter s (dimensionless: scaled ĉ = c/c_ref, ω̂ = ω/ω_ref);
    `multipliers` the Floquet multipliers (5N, largest modulus first; NaN without
    `stability`); `stable` (bool: largest |multiplier| ≤ 1 + `STABILITY_MARGIN`; False where
    the multipliers are NaN, i.e. not computed); `fold` (bool: the frequency component of the tangent
    changed sign since the previous point, a fold between them); `bifurcation` 0 none, 1 fold,
    2 Neimark–Sacker (a complex pair left or entered the unit circle), 3 period doubling (a
    real multiplier crossed −1), each between the previous point and this one;
    `evaluations` residual + Jacobian evaluations of the point's corrector (each with one jvp
    for ∂R/∂ω); `residual` max|R|/f0; `coefficients` (point, 2, N, K) (m).
    `stop` says why the curve ended (one of `STOPS`); `sweep` "frequency" or "rpm".
    """

    frequency: np.ndarray
    rpm: np.ndarray
    blade_1x: np.ndarray
    tenon_1x: np.ndarray
    amplitude: np.ndarray
    arclength: np.ndarray
    multipliers: np.ndarray
    stable: np.ndarray
    fold: np.ndarray
    bifurcation: np.ndarray
    evaluations: np.ndarray
    residual: np.ndarray
    coefficients: np.ndarray
    stop: str = eqx.field(static=True)
    sweep: str = eqx.field(static=True)
    attrs: dict = eqx.field(static=True, default_factory=dict)

    @property
    def frequency_hz(self) -> np.ndarray:
        return self.frequency / (2.0 * np.pi)

    @property
    def n_points(self) -> int:
        return int(self.frequency.shape[0])

    def to_xarray(self):
        import xarray as xr

        n = self.blade_1x.shape[1]
        pt, bl = ("point",), ("point", "blade")
        data = {
            "frequency": (pt, self.frequency, "rad/s", "excitation angular frequency"),
            "frequency_hz": (pt, self.frequency_hz, "Hz", "excitation frequency"),
            "rpm": (pt, self.rpm, "rev/min", "rotating speed"),
            "blade_1x_real": (bl, self.blade_1x.real, "m", "trunk 1x, real part"),
            "blade_1x_imag": (bl, self.blade_1x.imag, "m", "trunk 1x, imaginary part"),
            "tenon_1x_real": (bl, self.tenon_1x.real, "m", "tenon 1x, real part"),
            "tenon_1x_imag": (bl, self.tenon_1x.imag, "m", "tenon 1x, imaginary part"),
            "amplitude": (bl, self.amplitude, "m", "trunk amplitude (max-min)/2"),
            "arclength": (pt, self.arclength, "1", "continuation parameter (scaled)"),
            "multiplier_real": (("point", "multiplier"), self.multipliers.real, "1",
                                "Floquet multiplier, real part"),
            "multiplier_imag": (("point", "multiplier"), self.multipliers.imag, "1",
                                "Floquet multiplier, imaginary part"),
            "stable": (pt, self.stable.astype(np.int8), "1", "1 stable, 0 unstable"),
            "fold": (pt, self.fold.astype(np.int8), "1", "fold since the previous point"),
            "bifurcation": (pt, self.bifurcation, "1",
                            "0 none, 1 fold, 2 Neimark-Sacker, 3 period doubling"),
            "evaluations": (pt, self.evaluations, "1", "residual evaluations of the corrector"),
            "residual": (pt, self.residual, "1", "max|R|/f0"),
            "coefficients": (("point", "row", "blade", "coefficient"), self.coefficients, "m",
                             "Fourier coefficients [a0, a1..aH, b1..bH] of x_t, x_b"),
        }
        ds = xr.Dataset(
            {k: xr.DataArray(v, dims=d, attrs={"units": u, "long_name": ln})
             for k, (d, v, u, ln) in data.items()},
            coords={"point": np.arange(self.n_points), "blade": np.arange(n),
                    "row": ["tenon", "blade"]})
        ds.attrs.update({"kind": "frequency_response", "stop": self.stop, "sweep": self.sweep,
                         **self.attrs})
        return ds

    def to_netcdf(self, path) -> None:
        from .._files import atomic_write

        ds = self.to_xarray()
        atomic_write(path, lambda tmp: ds.to_netcdf(tmp))


# ---------------------------------------------------------------------------------------------
# The corrector (jitted, one compile per disk size and laws, H and M)


def _omega_derivative(sweep, c, omega, hb):
    return jax.jvp(lambda w: residual(sweep.at(w), c, hb), (omega,), (jnp.ones_like(omega),))[1]


def _correct_one(sweep: Sweep, hb: HarmonicBalance, c_pred, w_pred, t_c, t_w, c_ref, w_ref,
                 tolerance, max_iterations):
    """Newton on the bordered system from the predictor (c_pred, w_pred); tangent (t_c, t_w)
    in scaled units. Returns (c, ω, max|R|/f0, evaluations, converged, b = −J⁻¹R_ω at the last
    iterate (m per rad/s)). One curve; `_correct` maps it over the curves traced at once."""
    f0 = sweep.at(w_pred).force_amplitude
    scale = jnp.where(f0 > 0, f0, 1.0)

    def evaluate(c, w):
        res, jac = _residual_and_jacobian(sweep.at(w), c, hb)
        r_w = _omega_derivative(sweep, c, w, hb)
        a = _block_solve(jac, -res)
        b = _block_solve(jac, -r_w)
        return jnp.max(jnp.abs(res)) / scale, a, b

    # A damped Newton: a step that raises max|R| is halved (at most `BACKTRACKS` times) and
    # tried again from the same point. Each try is one loop iteration with one evaluation,
    # so the program holds a single copy of the evaluation and every try is counted. At the
    # converged laws (the tenon's tanh of 2e-5 m/s) the full step from a predictor a few Hz
    # away converges slowly or not at all: 12 blades, H = 10, M = 4096, 30 evaluations for
    # the first 3.8 Hz step against 16 damped, and 40 points reached 212.3 Hz undamped
    # against 222.4 Hz damped from 200 Hz; on 3 blades the undamped step failed and was halved
    # (docs/harmonic_balance.md). It also keeps the corrector near its predictor: undamped, it
    # jumped across a sharper gap law's overhang onto the far branch, and the curve missed
    # both folds (tests/test_response.py). Where every full step lowers the residual nothing
    # changes.
    def cond(s):
        return ~s["done"] & (s["it"] < max_iterations) & jnp.isfinite(s["top"])

    def body(s):
        c, w = s["c"], s["w"]
        g = jnp.sum(t_c * (c - c_pred)) / c_ref + t_w * (w - w_pred) / w_ref
        dw = -(g + jnp.sum(t_c * s["a"]) / c_ref) / (jnp.sum(t_c * s["b"]) / c_ref + t_w / w_ref)
        new = s["halvings"] == 0  # a new Newton step from (c, ω), else the last one halved
        dw = jnp.where(new, dw, s["dw"])
        alpha = jnp.where(new, 1.0, 0.5 ** s["halvings"].astype(w.dtype))
        # c + a + Δω·b at α = 1, the undamped update to the bit
        da = jnp.where(new, s["a"], s["da"])
        db = jnp.where(new, s["b"], s["db"])
        c_try, w_try = c + alpha * da + (alpha * dw) * db, w + alpha * dw
        top, a, b = evaluate(c_try, w_try)
        take = (top <= s["top"]) | (s["halvings"] >= BACKTRACKS)
        keep = lambda x_try, x: jnp.where(take, x_try, x)  # noqa: E731
        return dict(c=keep(c_try, c), w=keep(w_try, w), top=keep(top, s["top"]),
                    a=keep(a, s["a"]), b=keep(b, s["b"]), da=da, db=db, dw=dw,
                    halvings=jnp.where(take, 0, s["halvings"] + 1), it=s["it"] + 1,
                    done=take & (top <= tolerance))

    top, a, b = evaluate(c_pred, w_pred)
    init = dict(c=c_pred, w=w_pred, top=top, a=a, b=b, da=jnp.zeros_like(a),
                db=jnp.zeros_like(b), dw=jnp.zeros_like(w_pred),
                halvings=jnp.zeros((), jnp.int32), it=jnp.ones((), jnp.int32),
                done=top <= tolerance)
    out = jax.lax.while_loop(cond, body, init)
    ok = out["done"] & jnp.all(jnp.isfinite(out["c"])) & jnp.isfinite(out["w"])
    return out["c"], out["w"], out["top"], out["it"], ok, out["b"]


# Every curve of a batch is one lane: its own sweep (disk values, crack, seed), predictor,
# tangent and scales; the solver, tolerance and iteration budget are shared. A lane whose
# curve has stopped is handed its last point again and its result dropped.
_correct = eqx.filter_jit(eqx.filter_vmap(
    _correct_one, in_axes=(0, None, 0, 0, 0, 0, 0, 0, None, None)))
_first_points = eqx.filter_jit(eqx.filter_vmap(
    lambda sweep, hb, omega: solve_periodic(sweep.at(omega), hb), in_axes=(0, None, None)))


# ---------------------------------------------------------------------------------------------
# Stability: Hill's method, and the monodromy matrix of the time integration


def _orbit(sweep: Sweep, hb: HarmonicBalance, c, omega):
    """The system at ω, the sample times t_j = jT/M (s) and the periodic state there (M, 5, N):
    x and ẋ from the coefficients, the slider state w by the harmonic balance's own march."""
    system = sweep.at(omega)
    m = hb.samples_per_period
    ts = 2.0 * jnp.pi * jnp.arange(m) / m / omega
    w = _march(system, c[1] - jnp.roll(c[1], -1, axis=0), hb)
    x = synthesize(c, m)
    v = synthesize(derivative(c, omega), m)
    return system, ts, jnp.concatenate([x, v, w[:, None, :]], axis=1)


def _linearisation(system, ts, ys):
    """A(t_j) = ∂f/∂y of `equations_of_motion` at the samples, (M, 5N, 5N) (1/s), and max|A|
    over the period of every state's row and column (0: an inert state)."""
    m, n = ys.shape[0], ys.shape[2]
    jac = jax.vmap(jax.jacfwd(lambda t, y: equations_of_motion(t, y, system), argnums=1))(ts, ys)
    jac = jac.reshape(m, 5 * n, 5 * n)
    activity = jnp.maximum(jnp.max(jnp.abs(jac), axis=(0, 1)), jnp.max(jnp.abs(jac), axis=(0, 2)))
    return jac, activity


@eqx.filter_jit
def _hill_matrix(sweep: Sweep, hb: HarmonicBalance, c, omega):
    """The first-order Hill matrix H_A − I⊗D (5N·K square, 1/s) about the periodic state, and
    max|A| over the period of every state's row and column (to drop inert states)."""
    n, k = c.shape[1], c.shape[2]
    h = (k - 1) // 2
    system, ts, ys = _orbit(sweep, hb, c, omega)
    jac, activity = _linearisation(system, ts, ys)
    blocks = product_block(jac, h)  # (5N, 5N, K, K)
    big = jnp.transpose(blocks, (0, 2, 1, 3)).reshape(5 * n * k, 5 * n * k)
    dmat = derivative_matrix(h, omega)
    big = big - jnp.kron(jnp.eye(5 * n, dtype=c.dtype), dmat)
    return big, activity


@eqx.filter_jit
def _monodromy_matrix(sweep: Sweep, hb: HarmonicBalance, c, omega, rtol=MONODROMY_RTOL):
    """∂Φ/∂y(0) (5N square) of one period of the IMEX integration from the point's state at
    t = 0 (`jax.jacfwd` with the steps held, rtol `MONODROMY_RTOL`), the states' activity as
    `_hill_matrix`'s, and whether the integration succeeded."""
    system, ts, ys = _orbit(sweep, hb, c, omega)
    _, activity = _linearisation(system, ts, ys)
    y0 = ys[0]
    period = 2.0 * jnp.pi / omega

    def one_period(y):
        sol = integrate_stats(system, y.reshape(y0.shape), 0.0, period,
                              jnp.zeros(1, y0.dtype), rtol=rtol,
                              atol=1e-3 * rtol, max_steps=MONODROMY_MAX_STEPS,
                              tangents=True)
        return sol.y_final.ravel(), sol.status

    mono, status = jax.jacfwd(one_period, has_aux=True)(y0.ravel())
    return mono, activity, status == Status.OK


def _harmonic_centre(vectors: np.ndarray, n_states: int, k: int) -> np.ndarray:
    """|Σ_j j·|p_j|²| / Σ|p_j|² of each eigenvector (columns) in the complex exponential basis
    p_0 = a_0, p_±j = (a_j ∓ i b_j)/2: how far from harmonic 0 its content is centred."""
    h = (k - 1) // 2
    q = vectors.reshape(n_states, k, -1)
    a0, a, b = q[:, :1], q[:, 1:h + 1], q[:, h + 1:]
    plus, minus = 0.5 * (a - 1j * b), 0.5 * (a + 1j * b)
    wp, wm, w0 = (np.abs(plus) ** 2).sum(0), (np.abs(minus) ** 2).sum(0), (np.abs(a0) ** 2).sum(0)
    j = np.arange(1, h + 1)[:, None]
    total = w0.sum(0) + wp.sum(0) + wm.sum(0)
    return np.abs((j * (wp - wm)).sum(0)) / total


_eig = jax.jit(jnp.linalg.eig)
_eigvals = jax.jit(jnp.linalg.eigvals)


def floquet_multipliers(matrix: np.ndarray, activity: np.ndarray, n_blades: int, k: int,
                        period: float) -> np.ndarray:
    """Floquet multipliers (complex, 5N, largest modulus first) from the Hill matrix: its
    eigenvalues λ, the 5N whose eigenvectors are centred nearest to harmonic 0, exp(λT).
    States whose row and column of A(t) vanish over the whole period (a slider with no shroud
    spring: it neither moves nor acts) have λ = 0 exactly: they are reported as 1, after the
    others (so `[0]` is the spectral radius of the active states)."""
    n_states = 5 * n_blades
    active = np.asarray(activity) > 0
    idx = np.concatenate([np.arange(s * k, (s + 1) * k) for s in np.flatnonzero(active)])
    sub = np.asarray(matrix)[np.ix_(idx, idx)]
    # jax's eig (LAPACK geev, one thread): numpy's OpenBLAS eig of the same matrix took 0.5 s
    # instead of 0.03 s on the loaded 2-core machine (thread oversubscription). A Python-level
    # call, never inside a multi-device chunk (`_cyclic.py`'s no-LAPACK rule is for those).
    lam, vec = (np.asarray(a) for a in _eig(sub))
    centre = _harmonic_centre(vec, int(active.sum()), k)
    keep = np.argsort(centre, kind="stable")[: int(active.sum())]
    mult = np.exp(lam[keep] * period)
    mult = mult[np.argsort(-np.abs(mult), kind="stable")]
    # inert states last: their multiplier 1 says nothing about the orbit's stability
    return np.concatenate([mult, np.ones(n_states - int(active.sum()), complex)])


def monodromy_multipliers(matrix: np.ndarray, activity: np.ndarray) -> np.ndarray:
    """Floquet multipliers (complex, 5N, largest modulus first) from the monodromy matrix: the
    eigenvalues of its active states' block, the inert states (`floquet_multipliers`) as 1
    after them."""
    matrix = np.asarray(matrix)
    active = np.flatnonzero(np.asarray(activity) > 0)
    mult = np.asarray(_eigvals(matrix[np.ix_(active, active)]))
    mult = mult[np.argsort(-np.abs(mult), kind="stable")]
    return np.concatenate([mult, np.ones(matrix.shape[0] - active.size, complex)])


def _stability_method(stability, disk: Disk):
    """None, "hill" or "monodromy": `stability` as given, True resolved by the disk's laws."""
    if stability is True:
        return "monodromy" if _has_friction(disk) else "hill"
    return stability or None


# ---------------------------------------------------------------------------------------------
# The curve


def _tangent(b, c_ref, w_ref, direction):
    """Unit tangent (t_c, t_w) in scaled units along (b, 1) (physical), oriented by the sign of
    its dot product with `direction` (a previous tangent, or (0, ±1) at the start)."""
    t_c, t_w = b / c_ref * w_ref, 1.0
    norm = math.sqrt(float(np.sum(t_c**2)) + 1.0)
    t_c, t_w = t_c / norm, t_w / norm
    d_c, d_w = direction
    if float(np.sum(t_c * d_c)) + t_w * d_w < 0:
        t_c, t_w = -t_c, -t_w
    return t_c, t_w


def _classify(prev: np.ndarray, cur: np.ndarray, fold: bool) -> int:
    """0 none, 1 fold, 2 Neimark–Sacker, 3 period doubling: what crossed the unit circle."""
    out_prev, out_cur = np.abs(prev) > 1 + STABILITY_MARGIN, np.abs(cur) > 1 + STABILITY_MARGIN
    if not np.all(np.isfinite(prev)) or out_prev.sum() == out_cur.sum():
        return 1 if fold else 0
    if fold:
        return 1
    crossing = cur[np.argmin(np.abs(np.abs(cur) - 1.0))]
    if abs(crossing.imag) > 1e-6 * abs(crossing):
        return 2
    return 3 if crossing.real < 0 else 1


def frequency_response(disk: Disk, crack: Crack | None = None, *, seed: int = 0,
                       frequency_range: tuple[float, float] | None = None,
                       rpm_range: tuple[float, float] | None = None,
                       solver: HarmonicBalance | None = None, step: float = 0.05,
                       min_step: float = 1e-4, max_step: float = 2.0, max_turn: float = 0.3,
                       max_points: int = 200,
                       target_iterations: int = 4, max_iterations: int = 10,
                       stability: bool | str = True) -> FrequencyResponse:
    """The forced-response curve of one disk through an excitation-frequency or speed range by
    pseudo-arclength continuation of the harmonic balance (MODEL.md §6; module docstring).

    **Arguments:**

    - `disk`, `crack` (None: intact), `seed` (mistuning seed, integer in [0, 2**63)).
    - `frequency_range`: (start, end) excitation frequency (Hz, > 0): the system at the disk's
      own rpm (its rotating stiffness k_r fixed), only ω swept. Or
    - `rpm_range`: (start, end) speed (rev/min, > 0): ω = E0·Ω and the system re-assembled at
      every Ω (k_r(Ω), c_b(Ω); MODEL.md §2). Exactly one of the two. End < start sweeps down.
    - `solver`: the `HarmonicBalance` (H, M, tolerance; its `continuation` solves the first
      point only; its truncation check is not run along the curve). Default
      `HarmonicBalance()`.
    - `step`, `min_step`, `max_step`: arclength steps (scaled units: ĉ = c/c_ref with c_ref the
      first point's coefficient norm, ω̂ = ω/|ω_end − ω_start|), 0 < min_step ≤ step ≤ max_step.
    - `max_turn`: the largest angle (rad, in (0, π/2)) between consecutive tangents; a longer
      turn rejects the step, which is retried at half the length (resolves peaks a converging
      corrector alone would step over).
    - `max_points`: the point budget (≥ 2); `target_iterations` the corrector evaluations the
      step control aims at (step × clip(target/evaluations, 0.5, 2)); `max_iterations` a
      corrector's budget of evaluations (a halved Newton step counts as one), after which the
      step is halved and the point retried (below `min_step`: stop "corrector failure"). At
      the default (converged) laws use about `max_iterations=30, target_iterations=10`
      (docs/harmonic_balance.md).
    - `stability`: the Floquet multipliers of every point. True: Hill's method on a disk
      without tenon friction and shroud spring (the gap laws, where it was checked against
      the monodromy matrix), the monodromy matrix of one period of the time integration
      otherwise (Hill was measured wrong there; module docstring). "hill" or "monodromy"
      forces one ("hill" on a disk with friction warns, `HILL_WITH_FRICTION`); False none
      (multipliers NaN). The method used is in the result's `attrs["stability"]`.

    **Returns:** a `FrequencyResponse`; its `stop` says why it ended ("range reached", "point
    budget", "corrector failure", "first point not converged", "left the range"). Nothing is
    raised mid-curve.
    """
    return frequency_responses(
        disk, [(crack, seed)], frequency_range=frequency_range, rpm_range=rpm_range,
        solver=solver, step=step, min_step=min_step, max_step=max_step, max_turn=max_turn,
        max_points=max_points, target_iterations=target_iterations,
        max_iterations=max_iterations, stability=stability)[0]


def frequency_responses(disk: Disk, cases, *,
                        frequency_range: tuple[float, float] | None = None,
                        rpm_range: tuple[float, float] | None = None,
                        solver: HarmonicBalance | None = None, step: float = 0.05,
                        min_step: float = 1e-4, max_step: float = 2.0, max_turn: float = 0.3,
                        max_points: int = 200, target_iterations: int = 4,
                        max_iterations: int = 10,
                        stability: bool | str = True) -> tuple[FrequencyResponse, ...]:
    """The forced-response curves of several disks of one design, traced at once: `cases` is
    a sequence of (crack or None, seed) pairs, one curve each, in that order. The other
    arguments are `frequency_response`'s (which is this with one case).

    Every step of every curve is one lane of one vmapped corrector call, so the curves share
    its compile and each call's fixed cost; each curve keeps its own step length, tangent
    and stop, and the batch runs until the last curve stops (a stopped curve's lane idles).
    The lanes come in widths of 2, 4, 8, … (padded with copies of the first curve): one
    compiled program per width, and a curve alone (`frequency_response`, width 2) equals the
    same curve in a batch of two bit for bit (`tests/test_response.py`).
    """
    cases = list(cases)
    if not cases:
        raise ValueError("frequency_responses: cases = []: allowed one or more (crack or "
                         "None, seed) pairs.")
    for i, case in enumerate(cases):
        if not (isinstance(case, (tuple, list)) and len(case) == 2):
            raise TypeError(f"cases[{i}] = {case!r}: allowed a pair (crack or None, seed).")
        one_case("frequency_response", disk, case[0], case[1])
    hb = HarmonicBalance() if solver is None else solver
    instance("solver", hb, HarmonicBalance, "None or a bladejax.HarmonicBalance")
    if (frequency_range is None) == (rpm_range is None):
        raise ValueError("frequency_response: give exactly one of frequency_range (Hz) and "
                         f"rpm_range (rev/min); got frequency_range={frequency_range!r}, "
                         f"rpm_range={rpm_range!r}.")
    name, unit, span = (("frequency_range", "Hz", frequency_range) if rpm_range is None
                        else ("rpm_range", "rev/min", rpm_range))
    if not (isinstance(span, (tuple, list)) and len(span) == 2):
        raise ValueError(f"{name} = {span!r}: allowed a pair (start, end) in {unit}.")
    for i, v in enumerate(span):
        real(f"{name}[{i}]", v, unit, low=0.0, low_open=True)
    if span[0] == span[1]:
        raise ValueError(f"{name} = {span!r}: allowed start != end ({unit}).")
    real("step", step, "-", low=0.0, low_open=True)
    real("min_step", min_step, "-", low=0.0, low_open=True, high=step)
    real("max_step", max_step, "-", low=step)
    real("max_turn", max_turn, "rad", low=0.0, low_open=True, high=math.pi / 2, high_open=True)
    integer("max_points", max_points, low=2)
    integer("max_iterations", max_iterations, low=1, high=1000)
    integer("target_iterations", target_iterations, low=1, high=max_iterations)
    fits_in_memory("frequency_response", hb.working_bytes(disk.n_blades),
                   f"a harmonic balance of {disk.n_blades} blades, {hb.harmonics} harmonics")
    if not (isinstance(stability, bool) or stability in ("hill", "monodromy")):
        raise ValueError(f"stability = {stability!r}: allowed True, False, 'hill' or "
                         "'monodromy'.")
    method = _stability_method(stability, disk)
    if method == "hill" and _has_friction(disk):
        warnings.warn(HILL_WITH_FRICTION, stacklevel=3)

    dtype = jnp.result_type(float)
    per_rev = 2.0 * math.pi * disk.engine_order / 60.0
    if rpm_range is None:
        kind, (w_start, w_end) = "frequency", (2 * math.pi * span[0], 2 * math.pi * span[1])
    else:
        kind, (w_start, w_end) = "rpm", (per_rev * span[0], per_rev * span[1])
    intact = Crack(blade=0, depth=0.0, location=0.0)
    cracks = [intact if c is None else c for c, _ in cases]
    seeds = [int(q) for _, q in cases]
    # Lanes in widths of 2, 4, 8, …: one compiled corrector per width, not per curve count
    # (a compile costs ~20 s at the test sizes), and one curve alone runs the program of a
    # pair, so it equals the same curve in a batch bit for bit. The padding repeats the
    # first curve and is dropped.
    lanes = max(2, 1 << (len(cases) - 1).bit_length())
    cracks += [cracks[0]] * (lanes - len(cases))
    seeds += [seeds[0]] * (lanes - len(cases))

    sweep = jax.tree.map(lambda *xs: jnp.stack(xs),
                         *[_lane_sweep(disk, c, q, rpm_range is not None)
                           for c, q in zip(cracks, seeds)])
    sign = 1.0 if w_end > w_start else -1.0
    w_ref = abs(w_end - w_start)
    n, k = disk.n_blades, n_coefficients(hb.harmonics)
    # The tolerance as an array: an input of the jitted corrector, not part of its key, so
    # curves at other tolerances share its compile.
    first_hb = traced_values(dataclasses.replace(hb, truncation_check=False))
    hb = traced_values(hb)

    first = _first_points(sweep, first_hb, jnp.asarray(w_start, dtype))
    c0 = np.asarray(first.coefficients)
    points = [[] for _ in range(lanes)]  # per curve: (c, ω, residual, evaluations, s)
    stop = [None] * lanes
    for i in range(lanes):
        if int(first.status[i]) != Status.OK:
            stop[i] = "first point not converged"
            points[i].append((c0[i], w_start, float(first.residual[i]),
                              int(first.iterations[i]), 0.0))
    c_ref = np.maximum(np.linalg.norm(c0.reshape(lanes, -1), axis=1), 1e-300)
    refs = (jnp.asarray(c_ref, dtype), jnp.full(lanes, w_ref, dtype))  # traced, not static
    # One corrector evaluation at the root: its R_ω and J give the first tangent.
    zero_c = np.zeros_like(c0)
    c, w, top, it, ok, b = _correct(sweep, hb, jnp.asarray(c0), jnp.full(lanes, w_start, dtype),
                                    jnp.asarray(zero_c), jnp.ones(lanes, dtype), *refs,
                                    hb.tolerance, max_iterations)
    c, w, top, it, b = (np.asarray(x) for x in (c, w, top, it, b))
    tangent, tangents = [None] * lanes, [[(None, 1.0)] for _ in range(lanes)]
    for i in range(lanes):
        if stop[i] is None:
            points[i].append((c[i], float(w[i]), float(top[i]),
                              int(first.iterations[i]) + int(it[i]), 0.0))
            tangent[i] = _tangent(b[i], c_ref[i], w_ref, (zero_c[i], sign))
            tangents[i] = [tangent[i]]
    for i in range(len(cases), lanes):
        stop[i] = "padding"
    ds, arc = [step] * lanes, [0.0] * lanes
    while True:
        for i in range(lanes):
            if stop[i] is None and len(points[i]) >= max_points:
                stop[i] = "point budget"
        active = [i for i in range(lanes) if stop[i] is None]
        if not active:
            break
        c_pred, w_pred = np.array([p[-1][0] for p in points]), np.array([p[-1][1] for p in points])
        t_c, t_w = np.zeros_like(c_pred), np.ones(lanes)
        for i in active:
            t_c[i], t_w[i] = tangent[i]
            c_pred[i] = c_pred[i] + ds[i] * t_c[i] * c_ref[i]
            w_pred[i] = w_pred[i] + ds[i] * t_w[i] * w_ref
        out = _correct(sweep, hb, jnp.asarray(c_pred, dtype), jnp.asarray(w_pred, dtype),
                       jnp.asarray(t_c, dtype), jnp.asarray(t_w, dtype), *refs, hb.tolerance,
                       max_iterations)
        c, w, top, it, ok, b = (np.asarray(x) for x in out)
        for i in active:
            new_tangent = (_tangent(b[i], c_ref[i], w_ref, tangent[i]) if bool(ok[i])
                           else None)
            # A turn of more than `max_turn` between tangents: the step jumped over a bend
            # (or to another branch); retried shorter like a corrector failure.
            if not bool(ok[i]) or (float(np.sum(new_tangent[0] * t_c[i]))
                                   + new_tangent[1] * t_w[i] < math.cos(max_turn)):
                ds[i] *= 0.5
                if ds[i] < min_step:
                    stop[i] = "corrector failure"
                continue
            arc[i] += ds[i]
            points[i].append((c[i], float(w[i]), float(top[i]), int(it[i]), arc[i]))
            tangent[i] = new_tangent
            tangents[i].append(new_tangent)
            if sign * (w[i] - w_end) >= 0:
                stop[i] = "range reached"
            elif sign * (w[i] - w_start) < -0.5 * w_ref:
                stop[i] = "left the range"
            ds[i] = min(max_step, ds[i] * min(2.0, max(0.5, target_iterations / int(it[i]))))
    return tuple(
        _curve(disk, jax.tree.map(lambda x: x[i], sweep), hb, points[i], tangents[i], stop[i],
               kind, method, cracks[i], seeds[i])
        for i in range(len(cases)))


def _curve(disk, sweep, hb, points, tangents, stop, kind, method, crack, seed):
    """One traced curve's `FrequencyResponse`: its stability (`method`: None, "hill" or
    "monodromy") and derived outputs."""
    dtype = jnp.result_type(float)
    n, k = disk.n_blades, n_coefficients(hb.harmonics)
    coefficients = np.stack([p[0] for p in points])
    omega = np.array([p[1] for p in points])
    t_w = np.array([t[1] for t in tangents])
    fold = np.concatenate([[False], np.sign(t_w[1:]) != np.sign(t_w[:-1])])
    mult = np.full((len(points), 5 * n), np.nan + 0j)
    if method is not None and stop != "first point not converged":
        for p in range(len(points)):
            c, w = jnp.asarray(coefficients[p]), jnp.asarray(omega[p], dtype)
            if method == "hill":
                big, activity = _hill_matrix(sweep, hb, c, w)
                mult[p] = floquet_multipliers(np.asarray(big), np.asarray(activity), n, k,
                                              2 * np.pi / omega[p])
            else:  # a failed integration leaves the point's multipliers NaN (not stable)
                mono, activity, ok = _monodromy_matrix(sweep, hb, c, w)
                if bool(ok):
                    mult[p] = monodromy_multipliers(mono, activity)
    radius = np.abs(mult[:, 0])
    stable = radius <= 1 + STABILITY_MARGIN
    bif = np.array([0] + [_classify(mult[p - 1], mult[p], bool(fold[p]))
                          for p in range(1, len(points))], dtype=np.int8)
    h = hb.harmonics
    one_x = coefficients[..., 1] - 1j * coefficients[..., h + 1]  # (P, 2, N)
    orbit = np.stack([np.asarray(synthesize(jnp.asarray(cp[1]), max(hb.samples_per_period, 64)))
                      for cp in coefficients])  # (P, M, N)
    amplitude = 0.5 * (orbit.max(axis=1) - orbit.min(axis=1))
    rpm = np.array([float(sweep.rpm(jnp.asarray(w, dtype))) for w in omega])
    attrs = {"harmonics": h, "samples_per_period": hb.samples_per_period, "seed": int(seed),
             "stability": method or "none",
             "crack.blade": int(crack.blade), "crack.depth": float(crack.depth),
             "crack.location": float(crack.location), "n_blades": n,
             "engine_order": disk.engine_order}
    return FrequencyResponse(
        frequency=omega, rpm=rpm, blade_1x=one_x[:, 1], tenon_1x=one_x[:, 0],
        amplitude=amplitude, arclength=np.array([p[4] for p in points]), multipliers=mult,
        stable=stable, fold=fold, bifurcation=bif,
        evaluations=np.array([p[3] for p in points], dtype=np.int32),
        residual=np.array([p[2] for p in points]), coefficients=coefficients, stop=stop,
        sweep=kind, attrs=attrs)


def summary(curve: FrequencyResponse, label: str = "curve") -> str:
    """A plain-text summary: why it stopped, points, evaluations per point, folds, unstable
    points, and every blade's peak amplitude and its frequency (blades numbered 1 … N)."""
    peak = np.argmax(curve.amplitude, axis=0)
    lines = [f"{label}: {curve.sweep} sweep, {curve.n_points} points, stop: {curve.stop}; "
             f"{curve.evaluations[1:].mean() if curve.n_points > 1 else float('nan'):.2f} "
             f"residual evaluations per point after the first ({int(curve.evaluations[0])}); "
             f"folds at {np.round(curve.frequency_hz[curve.fold], 3).tolist()} Hz; "
             f"{int((~curve.stable).sum())} unstable points (stability: "
             f"{curve.attrs.get('stability', 'none')})",
             f"{'blade':>5} {'peak mm':>9} {'at Hz':>10}"]
    for b, p in enumerate(peak):
        lines.append(f"{b + 1:5d} {curve.amplitude[p, b] * 1e3:9.4f} {curve.frequency_hz[p]:10.3f}")
    return "\n".join(lines)
