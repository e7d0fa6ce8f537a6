"""Monte Carlo mistuning studies: detection, false alarms, localisation and POD (MODEL.md §7).

A study solves, for every crack depth × crack location, `n_seeds` mistuning realisations of the
disk (realisation r has the mistuning seed `base_seed + r` and the cracked blade `crack_blade`,
or a blade drawn by a seeded generator with `random_blade=True`), each against the uncracked disk
of the same realisation, and optionally `n_healthy` more uncracked disks (fresh seeds) that are
never used to set a threshold. Every case goes through one batched, resumable solve
(`run_cases`, the case list of `_study.CaseLayout`), and every window is read through one or
more sensor models before the features are taken (`_sensors.py`). The sensors see the same
simulated disks (one solve, several readings), so their comparison is paired.

Every case's sensor readings are drawn twice with independent noise (draws 0 and 1). Draw 0 is
"the" measurement; draw 1 of each uncracked reference is a second inspection of the same
healthy disk, on which the per-disk criterion's false-alarm rate is measured. The statistics
(`_statistics.py`) are computed once, into the frozen `MonteCarloResult` (`_results.py`).
"""


import jax
import numpy as np

from .._config import from_name
from .._engine._batch import run_cases
from .._engine._run import Run, as_run, refuses_removed_keywords
from .._model._disk import Crack, Disk, _host_bound, one_disk
from .._solvers._features import Features
from .._readings._pod import AbstractPODLink
from .._io._results import MonteCarloResult
from .._readings._sensors import SensorPanel, as_sensors
from .._engine._solve import SolveOptions, check_claims_the_2x, check_memory, solve_options
from .._readings._study import FEATURE_FIELDS, CaseLayout
from .._validate import (SEED_HIGH, SEED_WHY, boolean, float64_solve, instance, integer, real,
                        real_array, seed as check_seed)


def _sensor_first(features: Features, n_lead: int, draw: int) -> Features:
    """Features with leading axes (`n_lead` case axes, sensor, draw, ...) as (sensor, case
    axes, ...) of one draw."""
    def one(a):
        a = np.take(np.asarray(a), draw, axis=n_lead + 1)
        return np.moveaxis(a, n_lead, 0)

    return Features(**{k: one(getattr(features, k)) for k in FEATURE_FIELDS})


@refuses_removed_keywords
def montecarlo(disk: Disk, *, depths, locations, n_seeds: int, sensors=None, base_seed: int = 0,
               crack_blade: int = 0, random_blade: bool = False, blade_seed: int = 0,
               n_healthy: int = 0, noise_seed: int = 0, false_alarm_target: float = 0.05,
               threshold=None, detection_factor: float = 2.0, pod_link="log-logistic",
               options: SolveOptions | None = None, run: Run | None = None,
               **solve) -> MonteCarloResult:
    """A Monte Carlo mistuning study of crack detection, localisation and POD.

    **Arguments:**

    - `disk`: the Disk (its `mistuning_std` sets the spread of the realisations).
    - `depths`: crack depths a (m), each in (0, H). `locations`: distances l_c of the crack from
      the blade tip (m), in [0, L].
    - `n_seeds`: mistuning realisations (≥ 2); realisation r uses the seed `base_seed + r`
      (every seed, `base_seed + n_seeds + n_healthy - 1` the last, in [0, 2**63)).
    - `sensors`: the sensor(s) reading the windows before the features: None (exact), a std
      (m) of white noise, an `ExactSensor`/`WhiteNoise`/`TipTiming`, or a sequence of them (all
      read the same solved disks). References and hold-out disks are read the same way.
    - `crack_blade`: the cracked blade of every realisation; or `random_blade=True`: drawn per
      realisation from `numpy.random.default_rng(blade_seed)` (recorded in `blades`).
    - `n_healthy`: extra uncracked disks (seeds `base_seed + n_seeds + j`) on which the
      population threshold's false-alarm rate is measured out of sample.
    - `noise_seed`: case i's noise key is `fold_in(PRNGKey(noise_seed), i)` (i its index in the
      study's flat case list), so chunking and resuming do not change the noise.
    - `false_alarm_target`: the threshold is the (1 − target) quantile of the references'
      2x indicators; or `threshold`: a given value > 0 (one, or one per sensor; the 2x/1x
      indicator is ≥ 0, so 0 or below would flag every disk).
    - `detection_factor`: factor of the per-disk criterion (as `sweep`).
    - `pod_link`: "log-logistic" (default, MIL-HDBK-1823A) or "log-normal", or an
      `AbstractPODLink`.
    - `run`: how it runs, a `bladejax.Run` (None: `Run()`): chunk size, progress bar, where
      the chunks are solved (every local device by default, or Dask workers), and a
      `Checkpoint` to resume from.
    - `options`: a `SolveOptions` (None: the defaults), or its fields as keyword shortcuts
      (`transient_periods=…`, `solver=…`, `rtol=…`, …), not both.

    `depths` and `locations` are batches: non-empty 1-D lists, tuples or arrays of numbers.

    **Returns:** a `MonteCarloResult`. Failed solves are reported (status), never raised.
    """

    float64_solve("montecarlo")
    instance("disk", disk, Disk, "a bladejax.Disk")
    one_disk("montecarlo", disk)
    depths = real_array("depths", depths, "m", low=0.0, low_open=True,
                        high=_host_bound(disk.thickness), high_open=True, entry="Crack.depth")
    locations = real_array("locations", locations, "m", low=0.0, high=_host_bound(disk.length),
                           entry="Crack.location")
    n_seeds = int(integer("n_seeds", n_seeds, low=2))
    n_healthy = int(integer("n_healthy", n_healthy, low=0))
    base_seed = int(check_seed("base_seed", base_seed))
    noise_seed = int(check_seed("noise_seed", noise_seed))
    blade_seed = int(check_seed("blade_seed", blade_seed))
    last = base_seed + n_seeds + n_healthy - 1  # the last mistuning seed of the study
    if last >= SEED_HIGH:
        raise ValueError(f"base_seed + n_seeds + n_healthy - 1 = {base_seed} + {n_seeds} + "
                         f"{n_healthy} - 1 = {last} is out of range: allowed seeds in [0, "
                         f"{SEED_HIGH}) ({SEED_WHY}).")
    boolean("random_blade", random_blade)
    if not random_blade:
        integer("crack_blade", crack_blade, low=0)
        Crack(blade=crack_blade).validate(disk)
    real("false_alarm_target", false_alarm_target, low=0.0, high=1.0, low_open=True,
         high_open=True)
    real("detection_factor", detection_factor, low=0.0, low_open=True)
    if isinstance(pod_link, str):
        link = from_name(pod_link, AbstractPODLink, what="pod_link")
    else:
        link = instance("pod_link", pod_link, AbstractPODLink,
                        "'log-logistic', 'log-normal' or an AbstractPODLink")
    sensors = as_sensors(sensors)
    if threshold is not None:
        if isinstance(threshold, (list, tuple, np.ndarray, jax.Array)):
            values = real_array("threshold", threshold, low=0.0, low_open=True)
            if values.size not in (1, len(sensors)):
                raise ValueError(f"threshold = {threshold!r} has {values.size} values: allowed "
                                 f"one, or one per sensor ({len(sensors)}).")
        else:
            values = np.asarray([real("threshold", threshold, low=0.0, low_open=True)],
                                dtype=float)
        threshold = tuple(float(t) for t in np.broadcast_to(values, (len(sensors),)))
    run = as_run(run)
    options = solve_options(options, solve)
    check_claims_the_2x("montecarlo", options)
    for sensor in sensors:
        sensor.check(disk, options)
    # Before the case list is built: a chunk solved at once with its windows kept for the
    # sensors, and every case's Features per sensor and draw (two draws each).
    n = n_seeds * (1 + depths.size * locations.size) + n_healthy
    width = max(min(run.chunk_size, n), 2)
    check_memory("montecarlo", disk.n_blades, options, width=width, n_cases=n,
                 cases="n_seeds x (1 + len(depths) x len(locations)) + n_healthy",
                 readings=2 * len(sensors), windows=width)

    seeds = base_seed + np.arange(n_seeds, dtype=np.int64)
    healthy_seeds = base_seed + n_seeds + np.arange(n_healthy, dtype=np.int64)
    if random_blade:
        blades = np.random.default_rng(blade_seed).integers(0, disk.n_blades, size=n_seeds)
    else:
        blades = np.full(n_seeds, int(crack_blade))
    blades = blades.astype(np.int64)

    # Flat case list: references, hold-out healthy disks, then cracked (depth, location, r).
    layout = CaseLayout(depths=depths, locations=locations, seeds=seeds, blades=blades,
                        extra_seeds=healthy_seeds)
    panel = SensorPanel(sensors=sensors, engine_order=int(disk.engine_order))
    feats = run_cases(disk, **layout.cases(), options=options, run=run, measurement=panel,
                      measurement_seed=noise_seed)
    # feats leaves: (case, sensor, draw, ...): the parts get (sensor, ...) of one draw.
    reference, healthy, cracked = layout.split(feats)
    return MonteCarloResult(
        depths=depths, locations=locations, seeds=seeds, blades=blades,
        healthy_seeds=healthy_seeds, cracked=_sensor_first(cracked, 3, 0),
        reference=_sensor_first(reference, 1, 0),
        reference_repeat=_sensor_first(reference, 1, 1),
        healthy=_sensor_first(healthy, 1, 0),
        disk=disk, sensors=sensors, options=options,
        false_alarm_target=float(false_alarm_target), threshold=threshold,
        detection_factor=float(detection_factor), pod_link=link, random_blade=bool(random_blade),
        base_seed=base_seed, blade_seed=blade_seed, noise_seed=noise_seed)
