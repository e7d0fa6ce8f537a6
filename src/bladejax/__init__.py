"""bladejax: batched simulation of cracked, mistuned bladed disks (MODEL.md).

Solves need float64: turn it on with `jax.config.update("jax_enable_x64", True)` before any
computation. Without it every solving entry point (`simulate`, `sweep`, `montecarlo`,
`run_cases`, `solve_periodic`, `periodic_sensitivities`) raises a RuntimeError before anything
is compiled (in float32 the standard crack's 1x is 1.3 % off, 13x the accuracy criterion).
The library never changes the setting itself; the CLI and the tests turn it on.

Importing bladejax exposes every local CPU core as a jax device and turns on a per-user
persistent compilation cache, through jax's public configuration, unless the user chose
otherwise: their own device count or cache folder is kept, and `BLADEJAX_NO_HOST_DEVICES=1` /
`BLADEJAX_NO_COMPILE_CACHE=1` (or `compilation_cache(False)`) turn each off (`_devices.py`).
"""

# --- scale hook: before anything can start jax's backend (_devices.py) ---
from ._engine._devices import configure_on_import as _configure_on_import

_configure_on_import()
from ._engine._devices import compilation_cache as compilation_cache  # noqa: E402


def __getattr__(name):
    # `bladejax.local_cluster`: Dask is optional and slow to import, so only on first use.
    if name == "local_cluster":
        from ._engine._executor import local_cluster

        return local_cluster
    raise AttributeError(f"module 'bladejax' has no attribute {name!r}")
# --- end scale hook ---

from ._model._beam import (
    blade_damping as blade_damping,
    blade_mass as blade_mass,
    blade_stiffness as blade_stiffness,
    centrifugal_factor as centrifugal_factor,
    mistuned_stiffness as mistuned_stiffness,
    mistuning_factors as mistuning_factors,
    rotating_stiffness as rotating_stiffness,
)
from ._model._breathing import (
    AbstractBreathingLaw as AbstractBreathingLaw,
    CosineBreathing as CosineBreathing,
    ResponseBreathing as ResponseBreathing,
)
from ._model._contact import (
    AbstractShroudLaw as AbstractShroudLaw,
    JenkinsElement as JenkinsElement,
    MacroslipFriction as MacroslipFriction,
    MemorylessFriction as MemorylessFriction,
    UnilateralSpring as UnilateralSpring,
)
from ._model._crack import (
    crack_compliance as crack_compliance,
    crack_flexibility as crack_flexibility,
    open_crack_stiffness as open_crack_stiffness,
    tada_factor as tada_factor,
)
from ._model._disk import Crack as Crack, Disk as Disk
from ._model._dynamics import (
    BladedDiskSystem as BladedDiskSystem,
    assemble as assemble,
    breathing_stiffness as breathing_stiffness,
    equations_of_motion as equations_of_motion,
    explicit_rhs as explicit_rhs,
    forces as forces,
    implicit_rhs as implicit_rhs,
    power_balance as power_balance,
)

from ._version import __version__ as __version__
from ._solvers._features import (
    Features as Features,
    amplitude as amplitude,
    detection_indicator as detection_indicator,
    harmonics as harmonics,
    spectrum as spectrum,
    steadiness as steadiness,
)
from ._solvers._steady import (
    AbstractSteadyStateSolver as AbstractSteadyStateSolver,
    AbstractTimeIntegrator as AbstractTimeIntegrator,
)
from ._solvers._integrators import IMEX as IMEX
from ._solvers._periodic import PeriodicIMEX as PeriodicIMEX
from ._solvers._harmonic import (
    HarmonicBalance as HarmonicBalance,
    PeriodicSensitivities as PeriodicSensitivities,
    PeriodicSolution as PeriodicSolution,
    periodic_sensitivities as periodic_sensitivities,
    solve_periodic as solve_periodic,
)
from ._studies._response import (
    FrequencyResponse as FrequencyResponse,
    frequency_response as frequency_response,
    frequency_responses as frequency_responses,
)
from ._engine._solve import Result as Result, SolveOptions as SolveOptions
from ._status import STATUS_MESSAGES as STATUS_MESSAGES, Status as Status
from ._engine._run import (
    AbstractExecutor as AbstractExecutor,
    Checkpoint as Checkpoint,
    DaskExecutor as DaskExecutor,
    LocalDevices as LocalDevices,
    Run as Run,
)
from ._engine._batch import AbstractMeasurement as AbstractMeasurement, run_cases as run_cases
from ._engine._simulate import simulate as simulate
from ._readings._sensors import (
    AbstractSensor as AbstractSensor,
    ExactSensor as ExactSensor,
    SensorPanel as SensorPanel,
    TipTiming as TipTiming,
    WhiteNoise as WhiteNoise,
)
from ._readings._pod import (
    AbstractPODLink as AbstractPODLink,
    LogLogisticLink as LogLogisticLink,
    LogNormalLink as LogNormalLink,
    PODFit as PODFit,
    fit_pod as fit_pod,
)
from ._io._results import (
    MonteCarloResult as MonteCarloResult,
    SweepResult as SweepResult,
    load as load,
    load_montecarlo as load_montecarlo,
)
from ._studies._sweep import sweep as sweep
from ._studies._montecarlo import montecarlo as montecarlo
from ._studies._surrogate import (
    CrackSurrogate as CrackSurrogate,
    crack_surrogate as crack_surrogate,
    fit_surrogate as fit_surrogate,
)
from ._studies._identify import (
    CrackIdentification as CrackIdentification,
    MistuningIdentification as MistuningIdentification,
    Reading as Reading,
    identify_crack as identify_crack,
    identify_mistuning as identify_mistuning,
    reading as reading,
)
