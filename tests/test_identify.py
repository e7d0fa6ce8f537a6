"""Identification (issue 27): the surrogate against the solver, the right blade and an honest
interval on known truths, calibration on repeated noise, no false identification on an
uncracked disk, and clear errors for bad readings.

The module's surrogate is fitted to a reduced sweep (the sizes of test_sweep.py: 6 + 2
periods at 64 samples, chunks of 4, the Table 1 disk of 12 blades, so the chunk program is
shared): 4 ΔC nodes × 14 seeds = 56 cases. Truths of the real-solver checks are `simulate`d
with the same options (other seeds than the fit's).
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import bladejax as bj
from bladejax._studies._identify import feature_noise
from bladejax._studies._surrogate import flexibility

SMALL = dict(transient_periods=6, window_periods=2, samples_per_period=64)
DISK = bj.Disk()
N = DISK.n_blades


@pytest.fixture(scope="module")
def surrogate():
    return bj.crack_surrogate(DISK, n_nodes=4, small_losses=(), n_seeds=N + 2,
                              run=bj.Run(chunk_size=4, progress=False),
                              **SMALL)


_at_jit = eqx.filter_jit(lambda s, dc: s.at(dc))


def _at(s, dc):
    return _at_jit(s, jnp.asarray(dc, float))  # an array: one compile for every ΔC


def _synthetic(s, rng, blade, dc, dk, sensor_std=None):
    """Baseline and current readings drawn from the surrogate's own model: its prediction
    plus Gaussian noise of its model_std (and of `sensor_std` (6,), if given)."""
    noise = np.zeros(6) if sensor_std is None else np.nan_to_num(sensor_std)
    out = []
    for b, d in ((0, 0.0), (blade, dc)):
        y = np.asarray(s.predict(b, d, dk))
        std = np.hypot(np.roll(np.asarray(_at(s, d)[2]), b, axis=-1), noise[:, None])
        y = np.abs(y + rng.normal(size=y.shape) * std)
        out.append((y[0], y[1:].T))
    return out


def test_surrogate_predicts_a_crack_in_another_blade_of_another_disk(surrogate):
    """The surrogate is fitted with the crack in blade 0 on seeds 1000…; a crack in blade 7 of
    the disk of seed 3 (cyclic symmetry and the mistuning's linearity both used) is solved
    directly: every blade's 1x within 4 model_std plus 0.1 % (the solver's accuracy)."""
    crack = bj.Crack(blade=7, depth=1.3e-3, location=0.065)
    one = bj.simulate(DISK, crack, seed=3, **SMALL)
    dk = np.asarray(bj.mistuning_factors(DISK, 3))
    dc = float(bj.crack_flexibility(DISK, crack))
    pred = np.asarray(surrogate.predict(7, dc, dk))
    std = np.roll(np.asarray(surrogate.at(dc)[2]), 7, axis=-1)
    err = np.abs(pred[1] - np.asarray(one.harmonics)[:, 0])
    assert np.all(err <= 4 * std[1] + 1e-3 * pred[1]), (err / pred[1], std[1] / pred[1])
    # the crack is seen: the cracked blade's 1x rose by far more than that error
    base = np.asarray(surrogate.predict(0, 0.0, dk))[1, 7]
    assert pred[1, 7] - base > 3 * (4 * std[1, 7] + 1e-3 * pred[1, 7])


@pytest.fixture(scope="module")
def solved_pair():
    """Seed 77: the uncracked disk, and a crack of 1.3 mm at 65 mm in blade 5."""
    crack = bj.Crack(blade=5, depth=1.3e-3, location=0.065)
    return (bj.simulate(DISK, None, seed=77, **SMALL), bj.simulate(DISK, crack, seed=77, **SMALL),
            crack)


def test_the_cracked_blade_and_its_stiffness_loss_from_solved_readings(surrogate, solved_pair):
    base, cur, crack = solved_pair
    r = bj.identify_crack(DISK, base, cur, surrogate=surrogate, model_error="independent")
    assert r.verdict == crack.blade and r.blade_probability[crack.blade] > 0.99
    dc = float(bj.crack_flexibility(DISK, crack))
    assert r.flexibility[1] <= dc <= r.flexibility[2], (r.flexibility, dc)
    # depth and location are not separated: the truth is inside both marginal intervals,
    # and the location interval spans most of the box (a curve of equal ΔC crosses it)
    assert r.depth[1] <= crack.depth <= r.depth[2]
    assert r.location[1] <= crack.location <= r.location[2]
    assert r.location[2] - r.location[1] > 0.4 * (DISK.length - 0.1 * DISK.length)
    assert 0.0 <= r.misfit.min() and r.posterior.shape == (40, 40)
    # the mistuning: every blade's δk within 4 std of the truth
    m = r.mistuning
    dk = np.asarray(bj.mistuning_factors(DISK, 77))
    assert np.all(np.abs(m.deviation - dk) <= 4 * m.std), (m.deviation - dk) / m.std


def test_no_crack_on_an_uncracked_disk_read_twice_with_noise(surrogate, solved_pair):
    """The uncracked disk of seed 77 read twice by one white-noise sensor (independent noise):
    no crack, with a probability above 0.9."""
    base, _, _ = solved_pair
    sensor = bj.WhiteNoise(5e-6)
    options = bj.SolveOptions(**SMALL)

    def read(key):
        amp, harm, *_ = sensor.measure(base.blade_displacement, base.tenon_displacement,
                                       jax.random.PRNGKey(key), period=DISK.period,
                                       options=options, engine_order=1)
        return (np.asarray(amp), np.asarray(harm))

    r = bj.identify_crack(DISK, read(0), read(1), surrogate=surrogate, sensor=sensor,
                          model_error="independent")
    assert r.verdict == -1 and r.no_crack_probability > 0.9, r.summary()


def _calibration(s, repeats, grid, seed):
    """Share of truths inside the 90 % intervals (ΔC, depth, location given a crack; δk),
    the correct-blade rate and the false identifications, on readings drawn from the
    surrogate's own model with truths drawn from the prior (blade uniform, depth and
    location uniform over the box, continuous: `grid` is only the reported misfit's)."""
    rng = np.random.default_rng(seed)
    inside, hits, false_ids, dk_inside = [], 0, 0, []
    for _ in range(repeats):
        blade = rng.integers(N)
        a = rng.uniform(0.0, 0.6 * DISK.thickness)
        l_ = rng.uniform(0.1 * DISK.length, DISK.length)
        dc = float(flexibility(DISK, a, l_))
        dk = rng.normal(size=N) * float(DISK.mistuning_std)
        base, cur = _synthetic(s, rng, blade, dc, dk)
        r = bj.identify_crack(DISK, base, cur, surrogate=s, grid=grid,
                              model_error="independent")
        hits += r.verdict == blade
        inside.append([r.flexibility[1] <= dc <= r.flexibility[2],
                       r.depth[1] <= a <= r.depth[2], r.location[1] <= l_ <= r.location[2]])
        m = r.mistuning
        dk_inside.append(np.abs(m.deviation - dk) <= 1.6449 * m.std)
        healthy = _synthetic(s, rng, 0, 0.0, dk)
        false_ids += bj.identify_crack(DISK, *healthy, surrogate=s, grid=grid,
                                       model_error="independent").verdict >= 0
    return (np.mean(inside, axis=0), np.mean(dk_inside), hits / repeats, false_ids / repeats)


def test_prior_mass_of_the_flexibility_against_monte_carlo():
    """The box's prior mass of ΔC that the posterior uses (`_flexibility_prior`: c_θ inverted
    per location) against the empirical CDF of 200,000 cracks drawn uniformly over the box,
    at seven of its quantiles: within 4 binomial std (measured 1.3e-3 at most, 2026-12-25)."""
    from bladejax._studies._identify import _flexibility_prior

    rng = np.random.default_rng(0)
    box = ((0.0, 0.6 * DISK.thickness), (0.1 * DISK.length, DISK.length))
    a, l_ = rng.uniform(*box[0], 200_000), rng.uniform(*box[1], 200_000)
    dc = flexibility(DISK, a, l_)
    x = np.quantile(dc, [0.01, 0.1, 0.3, 0.5, 0.7, 0.9, 0.99])
    got = _flexibility_prior(DISK, x, *box)
    empirical = np.array([(dc <= v).mean() for v in x])
    assert np.max(np.abs(got - empirical)) < 4 * np.sqrt(0.25 / 200_000), got - empirical


def test_intervals_are_calibrated_on_repeated_noise(surrogate):
    """60 truths drawn from the prior's box: the 90 % intervals hold 0.9 ± 3.3 binomial std of
    the truths (the posterior on the line of ΔC is exact up to quadrature for truths drawn
    from its prior; measured 0.88, 0.92, 0.95 for ΔC, depth, location): on the 6 × 6 grid's
    midpoints, as until 2026-12-25, the ΔC intervals held 0.77 of these truths and failed.
    δk's Fisher intervals too (720 blade values), and at most 10 % false identifications."""
    cover, dk_cover, hits, false_ids = _calibration(surrogate, 60, (6, 6), seed=1)
    band = 3.3 * np.sqrt(0.09 / 60)
    assert np.all(np.abs(cover - 0.9) <= band), cover
    assert abs(dk_cover - 0.9) <= 3.3 * np.sqrt(0.09 / 720), dk_cover
    assert false_ids <= 0.10 and hits >= 0.5, (false_ids, hits)


# ---- the full model of the surrogate's error (the default) on a synthetic population -----
# The module's surrogate has 14 seeds, too few for the full covariance (39 for the 1x of 12
# blades). A population of 120 synthetic disks is made from its model instead, no solve:
# features = its prediction at the disk's δk and ΔC plus an error a + u·b + ε, where a and b
# belong to the disk (correlated between blades, the neighbours negatively, as measured on
# solved disks, STUDIES.md §2) and ε to each solve (independent: two readings of one disk are
# two solves).

_RHO = -0.5  # correlation of neighbouring blades' errors; ρ^d at cyclic distance d
_FLOOR = 0.05  # the solves' own error ε, a share of the surrogate's model_std at ΔC = 0


def _population_error(s, rng, n_disks):
    d = np.abs(np.arange(N)[:, None] - np.arange(N)[None, :])
    chol = np.linalg.cholesky(_RHO ** np.minimum(d, N - d))
    s0 = np.asarray(_at(s, 0.0)[2]).mean(axis=-1, keepdims=True)  # (6, 1): every blade alike
    a = s0 * np.einsum("ij,kfj->kfi", chol, rng.normal(size=(n_disks, 6, N)))
    b = s0 / s.loss[-1] * np.einsum("ij,kfj->kfi", chol, rng.normal(size=(n_disks, 6, N)))
    return a, b, _FLOOR * s0


def _truth(s):
    """The population's features (6, N) without error, as a function of (ΔC, δk), crack in
    blade 0: the surrogate's change from ΔC = 0 on an intact disk made cyclically symmetric
    (its centre averaged over the blades, its Jacobian over the cyclic shifts), as a tuned
    disk is; the fitted one's estimation noise would make the population prefer blade 0 even
    uncracked."""
    c0, j0, _ = _at(s, 0.0)
    c0, j0 = np.asarray(c0), np.asarray(j0)
    sym_c = np.broadcast_to(c0.mean(axis=-1, keepdims=True), c0.shape)
    sym_j = np.mean([np.roll(np.roll(j0, r, axis=-2), r, axis=-1) for r in range(N)], axis=0)

    def features(dc, dk):
        change = np.asarray(s.predict(0, dc, dk)) - np.asarray(s.predict(0, 0.0, dk))
        return sym_c + sym_j @ dk + change

    return features


def _as_reading(y):
    y = np.abs(y)  # the tiny 3x–5x may cross zero; identification uses the 1x
    return y[0], y[1:].T


@pytest.fixture(scope="module")
def population(surrogate):
    return _population(surrogate)


def _population(surrogate):
    """The surrogate fitted to 120 synthetic disks at the default node layout."""
    import dataclasses

    from bladejax._studies._surrogate import SMALL_LOSSES

    rng = np.random.default_rng(5)
    seeds = np.arange(3000, 3120)
    kr = float(bj.rotating_stiffness(DISK))
    u = np.concatenate([SMALL_LOSSES, surrogate.loss[1:]])
    dcs = u / (kr * (1 - u))
    depths = np.asarray(bj._studies._surrogate.depth_for(DISK, dcs, float(DISK.length)))
    a, b, floor = _population_error(surrogate, rng, seeds.size)
    truth = _truth(surrogate)
    y = np.empty((u.size + 1, seeds.size, 6, N))
    for q, seed in enumerate(seeds):
        dk = np.asarray(bj.mistuning_factors(DISK, int(seed)))
        for k, (uk, dck) in enumerate(zip(np.concatenate([[0.0], u]),
                                          np.concatenate([[0.0], dcs]))):
            y[k, q] = truth(dck, dk) + a[q] + uk * b[q] + floor * rng.normal(size=(6, N))

    def feats(y):
        lead = y.shape[:-2]
        z = np.zeros(lead)
        return bj.Features(
            amplitude=np.abs(y[..., 0, :]), harmonics=np.abs(np.swapaxes(y[..., 1:, :], -1, -2)),
            tenon_amplitude=np.zeros(lead + (N,)), tenon_harmonics=np.zeros(lead + (N, 5)),
            spectrum=np.zeros(lead + (N, 1)), steadiness=z, orbit_residual=z, contraction=z,
            window_rtol=z, status=np.zeros(lead, np.int64), num_steps=np.zeros(lead, np.int64),
            end_state=np.zeros(lead + (5, N)))

    sweep = dataclasses.replace(surrogate.sweep, depths=depths, seeds=seeds,
                                cracked=feats(y[1:, None]), reference=feats(y[0]))
    return bj.fit_surrogate(sweep)


def test_the_error_covariance_against_numpy(population):
    """`CrackSurrogate.covariance` at a node, between two nodes and below the first crack
    node, against numpy from the stored leave-one-out residuals."""
    s = population
    res = s.residuals[:, :, 1, :]  # the 1x, (G, S, N)
    nu = s.n_seeds - N - 1
    factor = (nu + 1) / (nu - 2 * N - 1)

    def node(k):
        joint = np.concatenate([res[0], res[k]], axis=1)
        return joint.T @ joint / s.n_seeds * factor

    cov = eqx.filter_jit(lambda s, dc: s.covariance(dc, (1,)))
    kr = s.tuned_stiffness
    dc_of = lambda u: u / (kr * (1 - u))  # noqa: E731
    interp = lambda u: np.concatenate([np.zeros(N), np.array([  # noqa: E731
        np.interp(u, s.loss, s.interpolation_std[:, 1, i]) for i in range(N)]) ** 2])
    for k, u in ((3, s.loss[3]), (1, 0.3 * s.loss[1]), (1, 0.0)):
        want = node(k) + np.diag(interp(u))
        np.testing.assert_allclose(np.asarray(cov(s, jnp.asarray(dc_of(u)))), want,
                                   rtol=1e-10, atol=1e-30)
    u = 0.25 * s.loss[4] + 0.75 * s.loss[5]
    want = 0.25 * node(4) + 0.75 * node(5) + np.diag(interp(u))
    np.testing.assert_allclose(np.asarray(cov(s, jnp.asarray(dc_of(u)))), want, rtol=1e-10)


def test_the_full_error_model_on_a_synthetic_population(surrogate, population):
    """50 disks of the synthetic population's law (new mistuning, truths drawn from the prior
    box), each read uncracked and cracked (two solves: independent ε), and read uncracked
    twice: with the default model_error = "full" the 90 % ΔC intervals hold 0.9 ± 3.3
    binomial std of the truths, are less than half as wide as the independent model's, and
    name the right blade on 20 % more disks; at most 10 % false identifications. Measured
    2026-12-25: coverage 0.90 (independent 0.98), median width ratio 0.12, right blade 0.84
    against 0.28, no false identification."""
    s = population
    rng = np.random.default_rng(11)
    a, b, floor = _population_error(surrogate, rng, 50)
    truth = _truth(surrogate)
    inside, width, hits = {}, {}, {}
    false_ids = 0
    for i in range(50):
        blade = int(rng.integers(N))
        depth = rng.uniform(0.0, 0.6 * DISK.thickness)
        loc = rng.uniform(0.1 * DISK.length, DISK.length)
        dc = float(flexibility(DISK, depth, loc))
        dk = rng.normal(size=N) * float(DISK.mistuning_std)
        local = np.roll(dk, -blade)

        def read(dc_):
            y = (truth(dc_, local) + a[i] + s.loss_of(dc_) * b[i]
                 + floor * rng.normal(size=(6, N)))
            return _as_reading(np.roll(y, blade, axis=-1))

        base, cur, again = read(0.0), read(dc), read(0.0)
        for model in ("full", "independent"):
            r = bj.identify_crack(DISK, base, cur, surrogate=s, model_error=model, grid=(6, 6))
            inside.setdefault(model, []).append(r.flexibility[1] <= dc <= r.flexibility[2])
            width.setdefault(model, []).append(r.flexibility[2] - r.flexibility[1])
            hits.setdefault(model, []).append(r.verdict == blade)
        false_ids += bj.identify_crack(DISK, base, again, surrogate=s, grid=(6, 6)).verdict >= 0
    cover = {m: np.mean(v) for m, v in inside.items()}
    narrower = np.median(np.asarray(width["full"]) / np.asarray(width["independent"]))
    right = {m: np.mean(v) for m, v in hits.items()}
    assert abs(cover["full"] - 0.9) <= 3.3 * np.sqrt(0.09 / 50), cover
    assert narrower < 0.5, narrower
    assert right["full"] >= right["independent"] + 0.2, right
    assert false_ids <= 5, false_ids


@pytest.mark.slow
def test_intervals_are_calibrated_on_many_repeats(surrogate):
    """As above with 400 truths and the default 40 × 40 reported grid."""
    cover, dk_cover, hits, false_ids = _calibration(surrogate, 400, (40, 40), seed=2)
    band = 3.3 * np.sqrt(0.09 / 400)
    assert np.all(np.abs(cover - 0.9) <= band), cover
    assert abs(dk_cover - 0.9) <= 3.3 * np.sqrt(0.09 / 4800)
    assert false_ids <= 0.05


def test_sensor_noise_of_the_harmonics_against_a_numpy_fit():
    """The std of the 1x amplitude that `feature_noise` states, against 4000 numpy draws of
    the reading: white noise through the FFT, and tip timing through a least-squares fit of
    the passages (12 probes, 2 revolutions)."""
    options = bj.SolveOptions(**SMALL)
    rng = np.random.default_rng(3)
    n = SMALL["window_periods"] * SMALL["samples_per_period"]
    t = np.arange(n) / SMALL["samples_per_period"]
    signal = 1e-3 * np.cos(2 * np.pi * t + 0.3)
    noisy = signal + 5e-6 * rng.normal(size=(4000, n))
    amp = 2 * np.abs(np.fft.rfft(noisy, axis=1)[:, SMALL["window_periods"]]) / n
    stated = feature_noise(bj.WhiteNoise(5e-6), DISK, options)[1]
    assert abs(np.std(amp) / stated - 1) < 0.05
    probes = 2 * np.pi * np.arange(12) / 12
    psi = np.tile(probes, 2)
    x = np.column_stack([np.ones(psi.size)] + [f(h * psi) for h in range(1, 6)
                                               for f in (np.cos, np.sin)])
    y = 1e-3 * np.cos(psi + 0.3) + 5e-6 * rng.normal(size=(4000, psi.size))
    coef = np.linalg.lstsq(x, y.T, rcond=None)[0]
    fit = np.hypot(coef[1], coef[2])
    stated = feature_noise(bj.TipTiming(probe_angles=probes, std=5e-6), DISK, options)[1]
    assert abs(np.std(fit) / stated - 1) < 0.05
    assert np.isnan(feature_noise(bj.WhiteNoise(5e-6), DISK, options)[0])  # amplitude


@pytest.mark.parametrize("bad, match", [
    (dict(current=(np.ones(N), np.ones((N, 4)))), r"current harmonics has shape \(12, 4\): "
                                                    r"allowed \(12, 5\)"),
    (dict(current=(np.ones(N), np.full((N, 5), np.nan))), r"current harmonics\[0, 0\] = nan"
                                                            r".*must be finite"),
    (dict(current=(np.ones(N), -np.ones((N, 5)))), r"current harmonics\[0, 0\] = -1.0 m is "
                                                     r"out of range: allowed amplitudes >= 0"),
    (dict(current=(np.ones(10), np.ones((10, 5)))), r"the disk has N = 12 blades; the "
                                                      r"reading has 10"),
    (dict(current=bj.Reading(amplitude=np.ones(N), harmonics=np.ones((N, 5)),
                             sensor=bj.WhiteNoise(5e-6))),
     r"baseline was read by 'exact' and current by 'white noise 5 um'"),
    (dict(current="file.nc"), r"current = 'file.nc' \(str\) has the wrong type"),
    (dict(features=("6x",)), r"features = \('6x',\): allowed"),
    (dict(prior_no_crack=1.0), r"prior_no_crack = 1.0 is out of range: allowed \(0, 1\)"),
    (dict(depth_range=(0.0, 2.4e-3)), r"beyond the surrogate"),
    (dict(model_error="diagonal"), r"model_error = 'diagonal': allowed one of \('independent', "
                                   r"'pairwise', 'full'\)"),
    (dict(model_error="full"), r"model_error = 'full' with 1 feature\(s\) of 12 blades needs a "
                               r"surrogate of at least 39 seeds .* this one has 14"),
])
def test_bad_input_is_refused_by_name(surrogate, bad, match):
    good = (np.ones(N), np.ones((N, 5)))
    kwargs = dict(baseline=good, current=good, surrogate=surrogate, model_error="independent")
    kwargs.update(bad)
    with pytest.raises((TypeError, ValueError), match=match):
        bj.identify_crack(DISK, **kwargs)


def test_a_disk_of_another_blade_count_and_noisy_amplitudes_are_refused(surrogate):
    with pytest.raises(ValueError, match=r"surrogate has N = 12 blades, the disk N = 10"):
        bj.identify_crack(bj.Disk(n_blades=10), (np.ones(10), np.ones((10, 5))),
                          (np.ones(10), np.ones((10, 5))), surrogate=surrogate,
                          model_error="independent")
    good = (np.ones(N), np.ones((N, 5)))
    with pytest.raises(ValueError, match=r"\['amplitude'\] cannot be used with 'white noise"):
        bj.identify_mistuning(DISK, good, surrogate=surrogate, sensor=bj.WhiteNoise(1e-6),
                              features=("amplitude", "1x"))


def test_the_command_line_prints_the_verdict_and_writes_the_figure(surrogate, solved_pair,
                                                                    tmp_path, capsys):
    """`bladejax identify CONFIG.toml` in process: a simulated case (the module's seed 77,
    crack in blade 5), and readings from a sweep file written by bladejax (the surrogate's own
    sweep: its seed 0 intact, and cracked at its third depth, in blade 0)."""
    from bladejax import cli

    surrogate.sweep.save(tmp_path / "sweep.nc")
    solve = "\n".join(f"{k} = {v}" for k, v in SMALL.items())
    common = f'[solve]\n{solve}\n\n[surrogate]\nfile = "{tmp_path / "sweep.nc"}"\n\n'
    sim = tmp_path / "sim.toml"
    # the module's surrogate has 14 seeds: too few for the default model_error = "full"
    sim.write_text(common + '[identify]\nmodel_error = "independent"\n\n'
                   "[simulate]\nseed = 77\nblade = 5\ndepth = 1.3e-3\n"
                   f'location = 0.065\n\n[output]\nfolder = "{tmp_path / "sim"}"\n')
    assert cli.main(["identify", str(sim)]) == 0
    out = capsys.readouterr().out
    assert "verdict: crack in blade 5" in out and "stiffness loss" in out
    assert (tmp_path / "sim" / "misfit.png").stat().st_size > 10_000
    assert "verdict: crack in blade 5" in (tmp_path / "sim" / "identification.txt").read_text()
    files = tmp_path / "files.toml"
    sweep = str(tmp_path / "sweep.nc")
    files.write_text(common + f'[identify]\nmodel_error = "independent"\n'
                     f'baseline = {{file = "{sweep}", seed_index = 0}}\n'
                     f'current = {{file = "{sweep}", depth_index = 2, location_index = 0, '
                     f'seed_index = 0}}\n\n[output]\nfolder = "{tmp_path / "files"}"\n')
    assert cli.main(["identify", str(files)]) == 0
    assert "verdict: crack in blade 0" in capsys.readouterr().out
    both = tmp_path / "both.toml"
    both.write_text(files.read_text() + "\n[simulate]\nseed = 1\n")
    assert cli.main(["identify", str(both)]) == 2
    assert "not both and not neither" in capsys.readouterr().err
