"""The IMEX integrator `bladejax._solvers._integrators.integrate` (KenCarp4, implicit tenon friction).

Checked against an independent tight diffrax solve of `bladejax.equations_of_motion` on the
standard case of issue 5 (the features within max(0.1 %, 1e-5 of 1x)), for its split of the
right-hand side, its tableaux (diffrax's), its status codes and under vmap.
"""

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import bladejax
from bladejax import cli
from bladejax._io import _netcdf
from bladejax._model import _dynamics as dynamics
from bladejax._solvers import _integrators as integrators
from _references import Stored
from helpers import SOFT

jax.config.update("jax_enable_x64", True)

DISK = bladejax.Disk(**SOFT)  # compared with explicit diffrax solves: the softer laws
CRACK = bladejax.Crack(blade=0, depth=1.3e-3, location=0.065)
T = DISK.period
N = DISK.n_blades


def _system(seed=0):
    return bladejax.assemble(DISK, CRACK, seed)


def _systems(seeds):
    return jax.vmap(lambda s: bladejax.assemble(DISK, CRACK, s))(jnp.asarray(seeds))


def _zero():
    return jnp.zeros((5, N))


def _features(xb, n_window):
    spec = np.abs(np.fft.rfft(np.asarray(xb), axis=0)) * 2.0 / xb.shape[0]
    return spec[np.arange(1, 6) * n_window].T  # (N, 5): 1x…5x


def _random_state(seed):
    rng = np.random.default_rng(seed)
    scale = np.array([[2e-5], [1.5e-3], [4e-2], [1.0], [5e-4]])
    return jnp.asarray(rng.normal(size=(5, N)) * scale)


@pytest.mark.parametrize("implicit_slider", [True, False])
def test_split_adds_up_to_equations_of_motion(implicit_slider):
    system = _system()
    for k in range(4):
        y = _random_state(k)
        full = bladejax.equations_of_motion(0.37 * k, y, system)
        split = (dynamics.explicit_rhs(0.37 * k, y, system, implicit_slider)
                 + dynamics.implicit_rhs(0.37 * k, y, system, implicit_slider))
        np.testing.assert_allclose(split, full, rtol=1e-12, atol=1e-12 * float(jnp.max(
            jnp.abs(full))))
        stiff = dynamics.implicit_rhs(0.0, y, system, implicit_slider)
        assert np.all(np.asarray(stiff)[[0, 1, 3]] == 0.0)  # only v_t (and w) rows are stiff


def test_jenkins_fast_path_matches_the_law():
    system = _system()
    law = system.shroud_law
    for k in range(4):
        y = _random_state(10 + k)
        d = y[1] - jnp.roll(y[1], -1)
        d_dot = y[3] - jnp.roll(y[3], -1)
        rate, drate = law.slider_rate(d, d_dot, y[4], system.shroud_stiffness,
                                      system.shroud_limit)
        ref, dref = jax.jvp(lambda w: law.force(d, d_dot, w, system.shroud_stiffness,
                                                system.shroud_limit)[1], (y[4],),
                            (jnp.ones_like(y[4]),))
        np.testing.assert_allclose(rate, ref, rtol=1e-13, atol=1e-300)
        np.testing.assert_allclose(drate, dref, rtol=1e-13, atol=1e-300)


def test_tableau_is_diffrax_kencarp4_and_has_order_3_in_both_parts():
    """The tableau is read from diffrax (not copied); assembled into the square additive form
    it satisfies the coupled order conditions up to order 3 and its ESDIRK diagonal is γ."""
    ours = integrators.KENCARP4
    explicit, implicit = diffrax.KenCarp4.tableau.tableaus
    ae, ai = np.asarray(ours.a_explicit), np.asarray(ours.a_implicit)
    b, c = np.asarray(ours.b), np.asarray(ours.c)
    for i in range(1, len(b)):
        assert np.array_equal(ae[i, :i], explicit.a_lower[i - 1])
        assert np.array_equal(ai[i, :i], implicit.a_lower[i - 1])
        assert ai[i, i] == ours.gamma == implicit.a_diagonal[i]
    assert np.array_equal(b, explicit.b_sol) and np.array_equal(ours.b_error, explicit.b_error)
    assert np.all(np.triu(ae) == 0) and np.all(np.triu(ai, 1) == 0) and ai[0, 0] == 0
    for a in (ae, ai):
        np.testing.assert_allclose(a.sum(axis=1), c, atol=1e-14)
    np.testing.assert_allclose(b.sum(), 1.0, atol=1e-14)
    np.testing.assert_allclose(b @ c, 1 / 2, atol=1e-14)
    np.testing.assert_allclose(b @ c**2, 1 / 3, atol=1e-14)
    for a1 in (ae, ai):  # coupled: Σ b_i a_ij c_j = 1/6 for every pairing of the two parts
        np.testing.assert_allclose(b @ a1 @ c, 1 / 6, atol=1e-14)
    # the embedded method (b - b_error) is of order 2 at least
    b_hat = b - np.asarray(ours.b_error)
    np.testing.assert_allclose([b_hat.sum(), b_hat @ c], [1.0, 0.5], atol=1e-14)


@pytest.mark.slow  # the full standard case; the default run checks a reduced one (test_accuracy)
def test_standard_case_features_match_tight_diffrax():
    """Standard case (seed 0): 50 periods from rest, 16-period window at 256 samples/period."""
    system = _system(0)
    ts = jnp.asarray((50 + np.arange(16 * 256) / 256) * T)

    @jax.jit
    def reference(system):
        sol = diffrax.diffeqsolve(
            diffrax.ODETerm(lambda t, y, args: bladejax.equations_of_motion(t, y, args)),
            diffrax.Tsit5(), 0.0, ts[-1], 1e-6, _zero(), args=system,
            saveat=diffrax.SaveAt(ts=ts, fn=lambda t, y, args: y[1]),
            stepsize_controller=diffrax.PIDController(rtol=1e-8, atol=1e-11, pcoeff=0.4,
                                                      icoeff=0.3),
            max_steps=1_000_000)
        return sol.ys

    @jax.jit
    def imex(system):
        # IMEX with its default transient rtol (1e-3) and the window at rtol 1e-3 (the
        # library's default window rtol is 3e-4).
        out = bladejax.IMEX().steady_window(system, _zero(), ts, rtol=1e-3, atol=1e-6,
                                            max_steps=200_000)
        return out.ys[:, 1], out.num_steps, out.status

    ref = _features(reference(system), 16)
    xb, steps, status = imex(system)
    assert int(status) == 0
    # explicit Tsit5 needs ≈ 85k (stability-limited); measured 31,985 (2026-12-20; the bound
    # was 25k before the 2026-12-17 tolerances, and this slow test was not rerun then)
    assert int(steps) < 40_000
    got = _features(xb, 16)
    allowed = np.maximum(1e-3 * ref, 1e-5 * ref[:, :1])
    assert np.all(np.abs(got - ref) <= allowed), np.max(np.abs(got - ref) / allowed)


def _short(system, y0, **kw):
    ts = jnp.asarray((2 + np.arange(64) / 32) * T)
    return integrators.integrate(system, y0, 0.0, ts[-1], ts, rtol=2e-3, atol=2e-6,
                                 max_steps=50_000, **kw)


@pytest.mark.slow  # the library-level checks are in test_sweep.py
def test_vmap_equals_one_case_at_a_time():
    """Each case of a batch comes out as when it is solved alone by the same compiled program
    (a batch holding only that case), to 1e-12: the lanes do not interact.

    A program compiled for another batch shape (or unbatched) is not bit-identical: XLA fuses it
    differently (FMA contraction, x/c as x·(1/c)), and the stiff stick-slip transient amplifies
    last-bit differences into step-size decisions. diffrax.Tsit5 on this model behaves the same
    (≈ 1e-5 m between batch shapes on this short transient), so those agree only to the solver
    tolerance, checked last.
    """
    seeds = [0, 3, 7, 11]
    systems = _systems(seeds)
    run = jax.jit(jax.vmap(lambda s: _short(s, _zero())))
    batched = run(systems)
    for i in range(len(seeds)):
        alone = run(jax.tree.map(lambda a: jnp.repeat(a[i:i + 1], len(seeds), axis=0), systems))
        for got, want in zip(batched, alone):
            np.testing.assert_allclose(got[i], want[0], rtol=1e-12, atol=1e-300)
    rev = run(jax.tree.map(lambda a: a[::-1], systems))  # reversed order: no cross-talk
    for got, want in zip(rev, batched):
        np.testing.assert_allclose(got[::-1], want, rtol=1e-12, atol=1e-300)
    assert np.all(np.asarray(batched[3]) == 0)
    ys, y_final, steps, status = jax.jit(lambda s: _short(s, _zero()))(_system(seeds[0]))
    assert int(status) == 0
    xb_scale = float(jnp.max(jnp.abs(batched[0][0, :, 1])))
    np.testing.assert_allclose(ys[:, 1], batched[0][0, :, 1], atol=1e-3 * xb_scale)


@pytest.mark.slow  # the library-level checks are in test_sweep.py
def test_saves_and_status_codes():
    system = _system(0)
    t_end = 0.5 * T
    ts = jnp.asarray([0.0, 0.1 * T, t_end])
    y0 = _random_state(5) * 0.1
    ys, y_final, steps, status = jax.jit(lambda s: integrators.integrate(
        s, y0, 0.0, t_end, ts, rtol=1e-4, atol=1e-7, max_steps=100_000))(system)
    assert int(status) == 0 and ys.shape == (3, 5, N)
    np.testing.assert_array_equal(ys[0], y0)  # the save point at t0 is the initial state
    np.testing.assert_allclose(ys[-1], y_final, rtol=1e-14, atol=1e-18)
    _, _, steps, status = integrators.integrate(system, y0, 0.0, t_end, ts, rtol=1e-4,
                                                atol=1e-7, max_steps=10)
    assert int(status) == 1 and int(steps) == 10
    _, _, _, status = integrators.integrate(system, y0.at[1, 3].set(jnp.nan), 0.0, t_end, ts,
                                            rtol=1e-4, atol=1e-7, max_steps=1000)
    assert int(status) == 2


def test_steady_window_switches_tolerance_at_the_window():
    ts = jnp.asarray((2 + np.arange(64) / 32) * T)
    # The transient rtol is an input (a leaf of IMEX): the loose and the tight run share one
    # trace and compile; diffrax needs max_steps static (a run stopped by max_steps, status 1,
    # is test_solver_output.py's test_unwritten_samples_are_nan, through the same integrator).
    solve = jax.jit(lambda system, y0, max_steps, transient_rtol: bladejax.IMEX(
        transient_rtol=transient_rtol).steady_window(system, y0, ts, rtol=1e-3, atol=1e-6,
                                                     max_steps=max_steps),
        static_argnums=(2,))
    loose = solve(_system(0), _zero(), 100_000, jnp.asarray(3e-2))
    tight = solve(_system(0), _zero(), 100_000, jnp.asarray(1e-3))
    assert int(loose.status) == 0 and loose.ys.shape == (64, 2, N)
    assert np.all(np.isfinite(loose.ys))
    assert int(loose.num_accepted) < int(tight.num_accepted)  # a cheaper transient
    # ... and the values: against a tight diffrax Dopri8 solve of the same equations, the run
    # whose transient is at the window's rtol 1e-3 is within 2e-4 of each field's largest value
    # (measured 2.5e-5) and the loose transient's error is larger but within its rtol 3e-2
    # (measured 9.3e-3: 2 periods from rest are not enough for it to decay).
    # (stored: tests/_references.py; the slow tests/test_references.py solves it again)
    stored = Stored("dopri8_soft_crack_four_periods")
    np.testing.assert_allclose(np.asarray(ts), stored.time, rtol=1e-15)
    ref = stored.displacements
    scale = np.max(np.abs(ref), axis=(0, 2))
    error = {name: np.max(np.abs(np.asarray(run.ys) - ref), axis=(0, 2)) / scale
             for name, run in (("loose", loose), ("tight", tight))}
    assert np.all(error["tight"] < 2e-4), error
    assert np.all(error["loose"] < 3e-2) and np.all(error["loose"] > error["tight"]), error
    bad = solve(_system(0), _zero().at[1, 3].set(jnp.nan), 100_000, jnp.asarray(3e-2))
    assert int(bad.status) == 2


def test_no_transient_starts_the_window_at_y0():
    ts = jnp.asarray(np.arange(32) / 32 * T)
    y0 = _random_state(4)
    out = bladejax.IMEX().steady_window(_system(0), y0, ts, rtol=1e-3, atol=1e-6,
                                        max_steps=100_000)
    assert int(out.status) == 0
    np.testing.assert_array_equal(np.asarray(out.ys[0]), np.asarray(y0[:2]))


@pytest.mark.parametrize("kwargs,message", [
    (dict(transient_rtol=0.0), r"transient_rtol = 0.0 is out of range: allowed \(0, 0.1\]"),
    (dict(transient_rtol=float("nan")), "transient_rtol = nan"),
    (dict(newton_iterations=0), "newton_iterations = 0 is out of range"),
])
def test_bad_imex_settings_name_the_value(kwargs, message):
    with pytest.raises(ValueError, match=message):
        bladejax.IMEX(**kwargs)


def test_integrate_defaults_are_imex_defaults():
    """`integrate` without options solves as `IMEX()` does (the two used to differ: 4 Newton
    iterations and an implicit slider against IMEX's 3 and explicit)."""
    import inspect

    defaults = {name: p.default for name, p in
                inspect.signature(integrators.integrate_stats).parameters.items()}
    imex = bladejax.IMEX()
    assert defaults["implicit_slider"] is imex.implicit_slider is False
    assert defaults["newton_iterations"] == imex.newton_iterations == 3


def test_solve_options_defaults_follow_the_solver():
    imex = bladejax.SolveOptions()
    assert isinstance(imex.solver, bladejax.IMEX) and (imex.rtol, imex.atol) == (3e-4, 3e-7)
    assert imex.solver.transient_rtol == 1e-3
    tsit5 = bladejax.SolveOptions(solver=diffrax.Tsit5())
    assert (tsit5.rtol, tsit5.atol) == (1e-6, 1e-9)
    assert bladejax.SolveOptions(rtol=1e-4).rtol == 1e-4
    with pytest.raises(TypeError, match=r"solver = 'rk4' \(str\) has the wrong type"):
        bladejax.SolveOptions(solver="rk4")
    with pytest.raises(ValueError, match="solver = 'Bogus' is not allowed"):
        cli.solver_from_name("Bogus")
    with pytest.raises(ValueError, match="rtol = -1.0 is out of range"):
        bladejax.SolveOptions(rtol=-1.0)


@pytest.mark.parametrize("options", [
    bladejax.SolveOptions(),
    bladejax.SolveOptions(solver=bladejax.IMEX(transient_rtol=3e-2, implicit_slider=True,
                                               newton_iterations=4), rtol=2e-4),
    bladejax.SolveOptions(7, 2, 32, diffrax.Dopri8(), 1e-9, 1e-12, 1000),
])
def test_solve_options_round_trip_through_attributes(options):
    attrs = _netcdf.config_attributes(options, "options")
    assert all(isinstance(v, (int, float, str)) for v in attrs.values())  # netCDF-able
    # as read back from a netCDF file: numpy scalars
    again = _netcdf.config_from_attributes({k: np.asarray(v)[()] if not isinstance(v, str)
                                            else v for k, v in attrs.items()}, "options",
                                           bladejax.SolveOptions)
    assert again == options


@pytest.mark.slow  # a reverse-mode compile of the solve (~1 min on 2 cores)
def test_reverse_mode_gradient_through_the_imex_solve():
    """What driving the IMEX solver by `diffrax.diffeqsolve` buys: reverse-mode derivatives
    (diffrax's checkpointed adjoint) through the default solve. d(Σ x_b(t_end)²)/d(blade
    stiffness) over a twentieth of a period from a random state, against central differences of the
    same solve at a tight tolerance (the step sequence is the same on both sides)."""
    y0 = _random_state(2) * 0.1
    ts = jnp.asarray([0.05 * T])
    system = _system(0)

    def objective(stiffness):
        s = eqx.tree_at(lambda s: s.blade_stiffness, system, stiffness)
        ys, _, _, status = integrators.integrate(s, y0, 0.0, ts[-1], ts, rtol=1e-8,
                                                 atol=1e-11, max_steps=20_000)
        return jnp.sum(ys[-1, 1] ** 2) * 1e6, status

    k = system.blade_stiffness
    grad, status = jax.jit(jax.grad(objective, has_aux=True))(k)
    assert int(status) == 0
    value = jax.jit(lambda kk: objective(kk)[0])
    for blade in (0, 5):
        dk = 1e-6 * k[blade]
        fd = (value(k.at[blade].add(dk)) - value(k.at[blade].add(-dk))) / (2 * dk)
        np.testing.assert_allclose(float(grad[blade]), float(fd), rtol=1e-4)
