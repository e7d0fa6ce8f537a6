"""The numbers of docs/harmonic_balance.md (2026-12-20, forced-response curves): the linear limit
against the exact FRF (frequency and rpm sweeps) and six points of the folding curve against a
fixed-step RK4 (monodromy, 1x of the 10th period, drift). Uses the references of
tests/test_response.py (run from the repository root: `PYTHONPATH=src python
sweeps/response_validation.py`)."""
import sys, time
sys.path.insert(0, str(__import__("pathlib").Path(__file__).resolve().parents[1] / "tests"))
import jax; jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp, numpy as np, bladejax, test_response as T, dataclasses
from bladejax._solvers._fourier import project
from helpers import LINEAR, linear_steady_state
disk = bladejax.Disk(n_blades=4, **LINEAR)
hb = bladejax.HarmonicBalance(harmonics=1, samples_per_period=8, continuation=(), truncation_check=False, tolerance=1e-12)
for sw in ("frequency", "rpm"):
    kw = dict(frequency_range=(150., 300.)) if sw == "frequency" else dict(rpm_range=(9000., 18000.))
    t = time.time(); c = bladejax.frequency_response(disk, seed=3, solver=hb, **kw); el = time.time() - t
    ex = T._linear_at(disk, c.frequency, 3) if sw == "frequency" else np.array([linear_steady_state(dataclasses.replace(disk, rpm=float(r)), 3) for r in c.rpm])
    err = max(np.abs(c.blade_1x - ex[:, :, 1]).max(axis=1).max() / 1, 0)
    rel = (np.maximum(np.abs(c.blade_1x - ex[:, :, 1]).max(1), np.abs(c.tenon_1x - ex[:, :, 0]).max(1)) / np.abs(ex).max(axis=(1, 2))).max()
    print(sw, "points", c.n_points, "evals/pt", c.evaluations[1:].mean(), "max rel err", rel, "s (incl compile)", round(el, 1))
fd = bladejax.Disk(**T.FOLD)
c = bladejax.frequency_response(fd, seed=0, frequency_range=(1200.0, 1000.0), solver=T.FOLD_HB, max_points=120)
print("fold points", c.n_points, "evals/pt", c.evaluations[1:].mean(), "first", c.evaluations[0], "folds", c.frequency_hz[c.fold])
for name, p in T._picks(c).items():
    system, y0 = T._on_branch(fd, c, p)
    ys = np.asarray(T._flow(system, y0, 2 * np.pi / c.frequency[p], 256, 30))
    last = ys[9 * 256 - 1:10 * 256 - 1, 1]
    cc = np.asarray(project(jnp.asarray(last), 1)); ox = cc[:, 1] - 1j * cc[:, 2]
    ends = ys[255::256, :2]; d = np.abs(ends - np.asarray(y0)[None, :2]).max(axis=(1, 2))
    mu = np.linalg.eigvals(np.asarray(T._monodromy(system, y0, 2 * np.pi / c.frequency[p]))); mu = mu[np.abs(mu - 1) > 1e-9]
    from scipy.optimize import linear_sum_assignment
    cost = np.abs(c.multipliers[p][:mu.size][:, None] - mu[None]); i, j = linear_sum_assignment(cost)
    print(f"{name:24s} f={c.frequency_hz[p]:.3f} stable={c.stable[p]} rho_hill={np.abs(c.multipliers[p,0]):.5f} rho_mono={np.abs(mu).max():.5f} maxdiff={cost[i,j].max():.2e} 1x_err/allow={(np.abs(ox - c.blade_1x[p]) / (1e-3 * np.abs(c.blade_1x[p]))).max():.3f} d1={d[0]:.2e} d30={d[-1]:.2e} amp={np.abs(c.blade_1x[p]).max():.2e}")
