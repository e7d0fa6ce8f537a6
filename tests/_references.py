"""Long independent reference solves that default-run tests compare against, kept in tests/data.

Each reference is a solve that shares no code with the library's IMEX integrator (diffrax's
explicit Dopri8 or Tsit5 on `bladejax.equations_of_motion`) at a tolerance far below what the
tests check; solving them took a third of test_solver_output.py's and test_default_path.py's
time in every run. The default run reads the stored arrays; tests/test_references.py (slow)
solves each again and checks that the stored file still holds these numbers, so a change of the
model that changes them fails there, and `python tests/_references.py [NAME ...]` writes them
anew (all of them without a name).

- `dopri8_linear_standard_seed3`: `simulate` of the linear-limit disk (helpers.LINEAR) at the
  standard size (50 + 16 periods, 256 samples/period), seed 3, intact, with diffrax Dopri8 at
  rtol 1e-10 / atol 1e-13 (test_solver_output.py's `_linear("table1", "tight")`).
- `dopri8_soft_reduced_crack`: `simulate(Disk(**helpers.SOFT), Crack())` on the reduced window
  (10 + 4 periods, 128 samples/period) with the same Dopri8 (test_solver_output.py's
  `standard_tight`).
- `tsit5_soft_steady_starts`: states on the steady orbits of the SOFT disk (helpers.SOFT) at
  t = 80 periods from rest (Tsit5 rtol 1e-9 / atol 1e-12, `helpers.integrate`): seed 0 intact
  (`mistuned_intact`) and with the default `Crack()` (`mistuned_crack`), and the tuned disk
  (`mistuning_std=0`, `tuned_intact`); test_dynamics.py's energy balance and travelling-wave
  symmetry start there, and check it (one period returns to the state; the window is steady).
- `dopri8_soft_crack_four_periods`: the SOFT disk with the key crack, seed 0, from rest, diffrax
  Dopri8 at rtol 1e-10 / atol 1e-13, x_t and x_b at t = (2 + j/32)·T, j < 64
  (test_integrators.py's `test_steady_window_switches_tolerance_at_the_window`).
- `imex_default_steady_starts`: states on the steady orbits of the default disk (seed 0) at
  the default laws, healthy (ΔC = 0) and with the default `Crack()`: the end states of a tight
  IMEX solve from rest (rtol 1e-5, transient 1e-4; 60 + 2 periods), test_regularisation.py's
  start for the Jenkins exponent's convergence. Not a reference but a start: the test checks
  the features it reads, not this state.
- `tsit5_default_key_crack_small`: the default disk with the key crack (1.3 mm at 65 mm,
  blade 0, seed 0) from rest, diffrax Tsit5 at rtol 1e-8 / atol 1e-11 (`helpers.integrate`),
  the states at the window times of `simulate(..., transient_periods=6, window_periods=2,
  samples_per_period=64)` (test_default_path.py's `default_from_rest`).
"""

import sys
from pathlib import Path

import numpy as np

DATA = Path(__file__).parent / "data"
TIGHT_DOPRI8 = dict(rtol=1e-10, atol=1e-13)
SMALL = dict(transient_periods=6, window_periods=2, samples_per_period=64)
REDUCED = dict(transient_periods=10, window_periods=4, samples_per_period=128)
KEY_CRACK = dict(blade=0, depth=1.3e-3, location=0.065)
RESULT_FIELDS = ("blade_displacement", "tenon_displacement", "time", "harmonics",
                 "tenon_harmonics", "amplitude", "tenon_amplitude", "status")


def _result_arrays(result) -> dict:
    return {k: np.asarray(getattr(result, k)) for k in RESULT_FIELDS}


def dopri8_linear_standard_seed3() -> dict:
    import diffrax as dfx

    import bladejax as bj
    from helpers import LINEAR

    result = bj.simulate(bj.Disk(**LINEAR), None, seed=3, solver=dfx.Dopri8(), **TIGHT_DOPRI8)
    return dict(_result_arrays(result), window_periods=result.options.window_periods)


def dopri8_soft_reduced_crack() -> dict:
    import diffrax as dfx

    import bladejax as bj
    from helpers import SOFT

    result = bj.simulate(bj.Disk(**SOFT), bj.Crack(), solver=dfx.Dopri8(), **TIGHT_DOPRI8,
                         **REDUCED)
    return dict(_result_arrays(result), window_periods=result.options.window_periods)


def tsit5_default_key_crack_small() -> dict:
    import bladejax as bj
    from helpers import integrate

    disk, crack = bj.Disk(), bj.Crack(**KEY_CRACK)
    options = bj.SolveOptions(**SMALL)
    times = np.asarray(options.window_times(float(disk.period)))
    system = bj.assemble(disk, crack, 0)
    states = integrate(system, times[-1], times, rtol=1e-8, atol=1e-11, dt0=1e-8)
    return {"time": times, "states": np.asarray(states)}


STEADY_PERIODS = 80


def dopri8_soft_crack_four_periods() -> dict:
    import diffrax as dfx
    import jax.numpy as jnp

    import bladejax as bj
    from helpers import SOFT

    disk = bj.Disk(**SOFT)
    ts = (2 + np.arange(64) / 32) * disk.period
    system = bj.assemble(disk, bj.Crack(**KEY_CRACK), 0)
    ys = dfx.diffeqsolve(
        dfx.ODETerm(bj.equations_of_motion), dfx.Dopri8(), 0.0, ts[-1], 1e-6,
        jnp.zeros((5, disk.n_blades)), args=system,
        saveat=dfx.SaveAt(ts=jnp.asarray(ts), fn=lambda t, y, args: y[:2]),
        stepsize_controller=dfx.PIDController(**TIGHT_DOPRI8), max_steps=1_000_000).ys
    return {"time": ts, "displacements": np.asarray(ys)}


def tsit5_soft_steady_starts() -> dict:
    import jax.numpy as jnp

    import bladejax as bj
    from helpers import SOFT, integrate

    out = {}
    for name, disk, crack in (("mistuned_intact", bj.Disk(**SOFT), None),
                              ("mistuned_crack", bj.Disk(**SOFT), bj.Crack()),
                              ("tuned_intact", bj.Disk(mistuning_std=0.0, **SOFT), None)):
        t0 = STEADY_PERIODS * disk.period
        system = bj.assemble(disk, crack, seed=0)
        out[name] = np.asarray(integrate(system, t0, jnp.array([t0]), rtol=1e-9, atol=1e-12)[0])
    out["t0"] = np.asarray(t0)
    return out


def imex_default_steady_starts() -> dict:
    import bladejax as bj

    f = bj.run_cases(bj.Disk(), depths=[0.0, bj.Crack().depth],
                     locations=[0.0, bj.Crack().location], seeds=[0, 0], blades=[0, 0],
                     options=bj.SolveOptions(solver=bj.IMEX(transient_rtol=1e-4), rtol=1e-5,
                                             atol=1e-8, transient_periods=60, window_periods=2,
                                             samples_per_period=128),
                     run=bj.Run(progress=False, executor=bj.LocalDevices(1)))
    assert np.all(np.asarray(f.status) == 0)
    return {"healthy": np.asarray(f.end_state)[0], "cracked": np.asarray(f.end_state)[1]}


REFERENCES = {f.__name__: f for f in (dopri8_linear_standard_seed3, dopri8_soft_reduced_crack,
                                      dopri8_soft_crack_four_periods, imex_default_steady_starts,
                                      tsit5_default_key_crack_small, tsit5_soft_steady_starts)}


class Stored:
    """A stored reference with its arrays as attributes (as the `Result` it was made of)."""

    def __init__(self, name: str):
        with np.load(DATA / f"{name}.npz") as data:
            for k in data.files:
                setattr(self, k, data[k])


def write(names) -> None:
    for name in names:
        np.savez_compressed(DATA / f"{name}.npz", **REFERENCES[name]())
        print(f"wrote {DATA / name}.npz")


if __name__ == "__main__":
    import jax

    jax.config.update("jax_enable_x64", True)
    jax.config.update("jax_num_cpu_devices", 1)  # as the tests: one device
    sys.path.insert(0, str(Path(__file__).parent))
    write(sys.argv[1:] or list(REFERENCES))
