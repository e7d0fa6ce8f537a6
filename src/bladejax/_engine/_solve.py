"""Time integration of one disk case, and of a batch of them in one vmapped solve.

From rest (or a given state) the equations of motion are integrated through `transient_periods`
excitation periods; the next `window_periods` are kept on a uniform grid of
`samples_per_period` samples per period (MODEL.md §7). Failures (max steps, non-finite state) are
reported per case through `status`, never raised, so one bad case cannot poison a batch.
"""

import dataclasses

import diffrax as dfx
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .._config import register
from .._model._disk import Crack, Disk
from .._model._dynamics import BladedDiskSystem
from .._solvers._features import (FEATURE_NAMES, Features, claimed_only, forwarded,
                                  solve_report, window_features)
from .._solvers._integrators import IMEX
from .._solvers._diffrax_solver import DiffraxSolver
from .._status import Status
from .._solvers._steady import AbstractSteadyStateSolver, Window
from .._validate import fits_in_memory, host_float, host_int, instance, integer, real


#: Upper bounds of the step controller's tolerances. The accuracy criterion of the features is
#: 0.1 % (or 1e-5 of the blade's 1x), and the loosest window tolerance measured to meet it is
#: rtol 3e-4 (docs/regularisation.md); at rtol 1e-2 the transient already misses it 3.6x. A
#: relative tolerance above 10 % lets each step err by a tenth of the response itself: it no
#: longer controls accuracy, so it is refused as a typo (2.0 for 2e-4), not run. atol (m, m/s):
#: 1e-3 m is the standard case's whole response (its 1x is 1.4e-3 m), so above it the absolute
#: part allows an error the size of the response.
MAX_RTOL = 0.1
MAX_ATOL = 1e-3
MAX_SAMPLES = 2**40  # (transient + window periods) × samples per period, see __check_init__
RTOL_WHY = ("a relative tolerance above 10 % controls no accuracy; the features need about "
            "3e-4")
ATOL_WHY = "in m and m/s; 1e-3 m is the size of the standard case's whole response"


@register
class SolveOptions(eqx.Module):
    """Options of the time integration (a change of a size, a count or the solver's kind
    compiles anew; of a tolerance, not).

    **Arguments:**

    - `transient_periods`: excitation periods integrated before the window (≥ 0).
    - `window_periods`: excitation periods in the steady window (≥ 1; even for `steadiness`).
    - `samples_per_period`: uniform samples per period in the window (≥ 16, so 5x is resolved).
    - `solver`: None or `bladejax.IMEX()` (the default): plain integration through
      `transient_periods` periods from `y0`, then the window integrated (the stiff tenon
      friction implicit, the shroud slider explicit unless `implicit_slider=True`).
      `bladejax.PeriodicIMEX()`: the periodic orbit by the Anderson-accelerated period map of
      the same integrator, with a certificate per case (`Status.NOT_CERTIFIED` otherwise);
      `transient_periods` is then its budget of period-map iterations and the window is the
      orbit's last period repeated (`_periodic.py`; ~3x fewer steps, not yet the default: see
      docs/solving.md). Any diffrax solver (e.g. `diffrax.Dopri8()` for a reference solve;
      PID step control over the whole run; kept as `DiffraxSolver(solver)`).
      Or `bladejax.HarmonicBalance()`: the periodic steady state directly (issue 13;
      `transient_periods`, `rtol`, `atol`, `max_steps` and `y0` are then unused, the window is
      synthesised from the Fourier coefficients; `Status.NOT_CONVERGED` if Newton did not
      converge, `Status.TRUNCATED` if its truncation check exceeds the accuracy criterion).
    - `rtol`, `atol`: tolerances of the adaptive step controller over the window (atol in the
      state's units, m and m/s), rtol in (0, 0.1] and atol in (0, 1e-3] (looser controls no
      accuracy: see `MAX_RTOL`). None: the solver's default, 3e-4 and 3e-7 for `IMEX` (with
      its transient at 1e-3: the loosest measured that keep every 1x–5x amplitude of the
      standard case within 0.1 % or 1e-5 of 1x of a tight solve; docs/regularisation.md),
      1e-6 and 1e-9 for a diffrax solver (whose step is limited by
      stability, not by the tolerance).
    - `max_steps`: step budget per case (accepted and rejected) before `Status.MAX_STEPS`, in
      [1, 2**63) (the step counters are int64).
    """

    # Static: what changes the compiled program's shapes or loops. The tolerances (here and
    # the solver's own) are leaves: the chunk program takes them as inputs (`_batch`), so
    # solves at other tolerances share one compile.
    transient_periods: int = eqx.field(static=True)
    window_periods: int = eqx.field(static=True)
    samples_per_period: int = eqx.field(static=True)
    solver: AbstractSteadyStateSolver
    rtol: float
    atol: float
    max_steps: int = eqx.field(static=True)

    def __init__(self, transient_periods: int = 50, window_periods: int = 16,
                 samples_per_period: int = 256,
                 solver: AbstractSteadyStateSolver | dfx.AbstractSolver | None = None,
                 rtol: float | None = None, atol: float | None = None,
                 max_steps: int = 2_000_000):
        solver = IMEX() if solver is None else solver
        # A diffrax solver cannot implement bladejax's interface itself: it is carried in one.
        solver = DiffraxSolver(solver) if isinstance(solver, dfx.AbstractSolver) else solver
        instance("solver", solver, AbstractSteadyStateSolver,
                 "None, bladejax.PeriodicIMEX(), bladejax.IMEX(), bladejax.HarmonicBalance() "
                 "or a diffrax solver "
                 "(e.g. diffrax.Tsit5())")
        default_rtol, default_atol = solver.default_tolerances()
        # Static fields hold Python numbers (hashable, one repr in a checkpoint fingerprint);
        # values of other types are kept as given for __check_init__ to refuse by name.
        self.transient_periods = host_int(transient_periods)
        self.window_periods = host_int(window_periods)
        self.samples_per_period = host_int(samples_per_period)
        self.solver = solver
        self.rtol = host_float(default_rtol if rtol is None else rtol)
        self.atol = host_float(default_atol if atol is None else atol)
        self.max_steps = host_int(max_steps)

    def __check_init__(self):
        for name, low in (("transient_periods", 0), ("window_periods", 1),
                          ("samples_per_period", 16)):
            integer(name, getattr(self, name), low=low)
        integer("max_steps", self.max_steps, low=1, high=2**63, high_open=True,
                why="the step counters are int64")
        real("rtol", self.rtol, low=0.0, low_open=True, high=MAX_RTOL, why=RTOL_WHY)
        real("atol", self.atol, "m, m/s", low=0.0, low_open=True, high=MAX_ATOL, why=ATOL_WHY)
        self.solver.check_options(self)
        # A window that cannot fit even for the smallest disk (2 blades) is refused here,
        # with the numbers; each solve checks its own disk and batch again.
        check_memory("SolveOptions (one case of a 2-blade disk)", 2, self, width=1)
        # The window's times t = (transient_periods + j / samples_per_period)·T must stay
        # resolved in float64: with (transient + window)·samples ≤ 2**40 a sample interval
        # is at least 2**52 / 2**40 = 4096 ulps of t (10**30 transient periods: none).
        samples = (self.transient_periods + self.window_periods) * self.samples_per_period
        if samples > MAX_SAMPLES:
            raise ValueError(
                f"(transient_periods + window_periods) x samples_per_period = "
                f"({self.transient_periods} + {self.window_periods}) x "
                f"{self.samples_per_period} = {samples} is out of range: allowed at most "
                f"2**40 = {MAX_SAMPLES} (the sample times t must stay resolved in float64: "
                "at 2**40 one sample interval is 4096 ulps of t).")

    def window_times(self, period: float) -> np.ndarray:
        """Sample times of the steady window (s)."""
        n = self.window_periods * self.samples_per_period
        return (self.transient_periods + np.arange(n) / self.samples_per_period) * period


SOLVE_FIELDS = tuple(f.name for f in dataclasses.fields(SolveOptions))


def case_bytes(n_blades: int, options: SolveOptions) -> int:
    """A lower bound of the bytes one case of a batch holds while it is solved (float64): its
    saved window (M, 2, N) and the window's times (M), M = window_periods × samples_per_period;
    one real FFT of the window for the features ((M/2 + 1) × N complex); the solver's own
    arrays (`working_bytes`: the state and its stages, or the harmonic balance's AFT arrays)."""
    m = options.window_periods * options.samples_per_period
    return (8 * (2 * m * n_blades + m) + 16 * (m // 2 + 1) * n_blades
            + options.solver.working_bytes(n_blades, options))


def features_bytes(n_blades: int, options: SolveOptions) -> int:
    """Bytes of one case's Features on the host (float64 and int64): amplitudes and 1x…5x of
    blades and tenons, the spectrum up to 6x (6·window_periods + 1 bins), the end state (5, N),
    five scalars."""
    return 8 * (n_blades * (12 + 6 * options.window_periods + 1 + 5) + 5)


def check_memory(label: str, n_blades: int, options: SolveOptions, *, width: int,
                 n_cases: int = 0, readings: int = 1, windows: int = 0,
                 cases: str = "") -> int:
    """Refuse (ValueError, with the numbers) a job that cannot fit in this machine's memory,
    before anything of its size is allocated: `width` cases solved at once (a chunk, or the
    copies `simulate` solves), the Features of `n_cases` cases × `readings` (sensors × draws)
    on the host, and `windows` more windows (M, 2, N) kept (a Result's, or a chunk's for the
    sensors). `cases` says what sets `n_cases` (e.g. "n_seeds x (1 + depths x locations)").
    Returns the bytes (a lower bound)."""
    m = options.window_periods * options.samples_per_period
    need = (width * case_bytes(n_blades, options) + 16 * m * n_blades * windows
            + n_cases * (readings * features_bytes(n_blades, options) + 32))
    what = (f"{width} case(s) solved at once, each of n_blades = {n_blades} blades with a "
            f"window of window_periods x samples_per_period = {options.window_periods} x "
            f"{options.samples_per_period} samples"
            + (f", and the features of {cases + ' = ' if cases else ''}{n_cases} case(s)"
               if n_cases else "")
            + (f" x {readings} readings" if n_cases and readings > 1 else ""))
    return fits_in_memory(label, need, what)


def solve_options(options: SolveOptions | None, shortcuts: dict) -> SolveOptions:
    """The SolveOptions of an entry point: `options` as given, or (None) one made of the
    keyword shortcuts (SolveOptions fields; none: the defaults). Both is a TypeError."""
    unknown = sorted(set(shortcuts) - set(SOLVE_FIELDS))
    if unknown:
        raise TypeError(f"unexpected keyword argument(s) {unknown}: allowed the SolveOptions "
                        f"fields {list(SOLVE_FIELDS)} (or options=SolveOptions(...)).")
    if options is None:
        return SolveOptions(**shortcuts)
    instance("options", options, SolveOptions, "None or a bladejax.SolveOptions")
    if shortcuts:
        raise TypeError(f"options = {options!r} and the keyword shortcuts {sorted(shortcuts)} "
                        "were both given: allowed one of them.")
    return options


def check_claims_the_2x(entry: str, options: SolveOptions) -> None:
    """The crack criterion of a study (MODEL.md §7) is the 2x: refuse, before any solve, a
    solver whose results do not report it (a harmonic balance claims the 1x alone unless
    asked, `HarmonicBalance.claimed`), rather than give every case a NaN indicator."""
    if options.solver.claimed_harmonics() < 2:
        raise ValueError(
            f"{entry}: the crack criterion needs the 2x, and solver = {options.solver!r} "
            "reports the 1x alone (HarmonicBalance.claimed = 1). Allowed: a time integration "
            "(IMEX, PeriodicIMEX, a diffrax solver) or HarmonicBalance(claimed=2…5), whose "
            "2x–5x carry Status.TRUNCATED where they miss the accuracy criterion.")


def solve_window(system: BladedDiskSystem, y0: Float[Array, "5 blades"], period: float,
                 options: SolveOptions) -> Window:
    """Solve one case: its `Window` (the window of [x_t, x_b] (m), status, steps, end state,
    steadiness and the period map's certificate).

    Pure and vmappable over `system` and `y0`; `options`' structure is static, its
    tolerances and `period` (s) may be traced (the chunk program's inputs).
    """
    ts = jnp.asarray(options.window_times(period), dtype=y0.dtype)
    return options.solver.window(system, y0, ts, period, options)


def solve_features(system: BladedDiskSystem, y0: Float[Array, "5 blades"], period: float,
                   options: SolveOptions) -> Features:
    """Integrate one case and reduce its window to Features (vmappable like `solve_window`)."""
    window = solve_window(system, y0, period, options)
    return claimed_only(window_features(window.ys[:, 1], window.ys[:, 0], options.window_periods,
                                        solve_report(window)),
                        options.solver.claimed_harmonics(), options.window_periods)


class Result(eqx.Module):
    """One simulated case: its steady window and features (MODEL.md §7). Lengths in metres.

    `time` (s), shape (M,); `blade_displacement`, `tenon_displacement` (m), shape (M, N);
    `amplitude`, `harmonics` (N, 5) for 1x…5x, `tenon_amplitude`, `tenon_harmonics`,
    `spectrum` (N, bins) up to 6x, `steadiness` (-), `status` (a `Status` code), `num_steps`
    and the other `Features` fields, each read as an attribute (`one.amplitude` is
    `one.features.amplitude`); and the `disk`, `crack` and mistuning `seed` that produced them.
    """

    time: Float[Array, " time"]
    blade_displacement: Float[Array, "time blades"]
    tenon_displacement: Float[Array, "time blades"]
    features: Features
    disk: Disk
    crack: Crack | None
    seed: int = eqx.field(static=True)
    options: SolveOptions = eqx.field(static=True)

    def __getattr__(self, name):
        # The features read as attributes (`one.amplitude` is `one.features.amplitude`), by
        # the rule every result uses (`_features.forwarded`).
        return forwarded(self, name, "features", FEATURE_NAMES)

    def __dir__(self):
        return sorted(set(super().__dir__()) | FEATURE_NAMES)

    @property
    def message(self) -> str:
        """The solver status in words."""
        return Status(int(self.status)).message


def traced_values(module: eqx.Module) -> eqx.Module:
    """`module` with its scalar values (non-static float fields, and 0-d arrays) as float64
    arrays of jax's default float type, so that a jitted function takes them as inputs: modules
    that differ only in such values share one compiled program. Static fields (what selects
    code) stay Python values."""
    dtype = jnp.result_type(float)
    names = [f.name for f in dataclasses.fields(module)
             if not f.metadata.get("static", False)
             # 0-d arrays too (a jnp.float32 scalar becomes float64 like every other input).
             and (isinstance(getattr(module, f.name), (float, np.floating))
                  or isinstance(getattr(module, f.name), (np.ndarray, jax.Array))
                  and np.ndim(getattr(module, f.name)) == 0)]
    return eqx.tree_at(lambda m: [getattr(m, n) for n in names], module,
                       [jnp.asarray(getattr(module, n), dtype) for n in names])


def traced_disk(disk: Disk) -> Disk:
    """The disk with its scalar values as arrays (`traced_values`), its laws' too, so that
    jitted solves take them as inputs: disks that differ only in such values (friction, gaps,
    stiffnesses, and the laws' slip velocities, gap smoothing and breathing scale) share one
    compiled program instead of compiling one each. What selects code stays a Python value:
    the static fields (sizes, switches, `JenkinsElement.exponent`,
    `MemorylessFriction.sharpness`), so a change of those compiles anew."""
    laws = ("tenon_law", "gap_law", "shroud_law", "breathing_law")
    disk = traced_values(disk)
    return eqx.tree_at(lambda d: [getattr(d, n) for n in laws], disk,
                       [traced_values(getattr(disk, n)) for n in laws])


def zero_state(disk: Disk) -> np.ndarray:
    """The state at rest, shape (5, N) (rows x_t, x_b, v_t, v_b, w)."""
    return np.zeros((5, disk.n_blades))
