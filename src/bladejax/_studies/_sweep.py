"""Sweeps over crack depth × crack location × mistuning seed, against uncracked references."""

from functools import partial

import numpy as np

from .._engine._batch import run_cases
from .._model._disk import Crack, Disk, _host_bound, one_disk
from .._io._results import SweepResult
from .._engine._batch import MIN_WIDTH
from .._engine._run import Run, as_run, refuses_removed_keywords
from .._engine._solve import SolveOptions, check_claims_the_2x, check_memory, solve_options
from .._readings._study import CaseLayout
from .._validate import SEED_HIGH, SEED_WHY, float64_solve, instance, integer, real, real_array
from .._engine._warmstart import check_warm_start, run_warm


@refuses_removed_keywords
def sweep(disk: Disk, *, depths, locations, seeds=(0,), crack_blade: int = 0,
          detection_factor: float = 2.0, options: SolveOptions | None = None,
          run: Run | None = None, warm_start: int | None = None, **solve) -> SweepResult:
    """Solve the grid crack depth × crack location × mistuning seed in one vmapped solve.

    Every seed's uncracked disk is solved too, as the reference the changes are measured
    against. All cases go through the same jitted, vmapped solve, in chunks of `run.chunk_size`.

    **Arguments:**

    - `disk`: the Disk. `depths`: crack depths a (m), each in [0, H). `locations`: distances
      l_c of the crack from the blade tip (m), each in [0, L]. `seeds`: mistuning seeds
      (integers in [0, 2**63)). All three are batches: non-empty 1-D lists, tuples, ranges or arrays (a
      single number is refused: write `[1e-3]`).
    - `crack_blade`: index of the cracked blade, in [0, N).
    - `run`: how it runs, a `bladejax.Run` (None: `Run()`): chunk size, progress bar, where
      the chunks are solved (every local device by default, or Dask workers), and a
      `Checkpoint` to resume from.
    - `warm_start`: None (every case from rest), or k: each cracked case starts from its
      seed's uncracked disk at the end of its window and runs k transient periods (the
      references run `transient_periods` from rest, as always; `_warmstart.py`).
    - `detection_factor`: a crack is detected when the 2x indicator exceeds this factor times
      the same disk's uncracked indicator (-).
    - `options`: a `SolveOptions` (None: the defaults), or its fields as keyword shortcuts
      (`transient_periods=…`, `solver=…`, `rtol=…`, …), not both.

    **Returns:** a `SweepResult`.
    """

    float64_solve("sweep")
    instance("disk", disk, Disk, "a bladejax.Disk")
    one_disk("sweep", disk)
    depths = real_array("depths", depths, "m", low=0.0, high=_host_bound(disk.thickness),
                        high_open=True, entry="Crack.depth")
    locations = real_array("locations", locations, "m", low=0.0, high=_host_bound(disk.length),
                           entry="Crack.location")
    seeds = real_array("seeds", seeds, low=0, high=SEED_HIGH, high_open=True, integers=True,
                       why=SEED_WHY)
    integer("crack_blade", crack_blade, low=0)
    Crack(blade=crack_blade).validate(disk)  # the bound against the disk, as simulate says it
    real("detection_factor", detection_factor, low=0.0, low_open=True)
    run = as_run(run)
    options = solve_options(options, solve)
    warm_start = check_warm_start(warm_start, options)
    check_claims_the_2x("sweep", options)
    # Before the case list is built: the chunks, every case's Features, and (warm starts) the
    # references' end states, solved all at once.
    n = seeds.size * (1 + depths.size * locations.size)
    check_memory("sweep", disk.n_blades, options, n_cases=n,
                 cases="len(seeds) x (1 + len(depths) x len(locations))", width=max(
        min(run.chunk_size, n), MIN_WIDTH,
        0 if warm_start is None else seeds.size))
    layout = CaseLayout(depths=depths, locations=locations, seeds=seeds,
                        blades=np.full(seeds.shape, crack_blade),
                        extra_seeds=np.zeros(0, seeds.dtype))
    # --- scale hook: warm starts (_warmstart.py) ---
    engine = run_cases if warm_start is None else partial(
        run_warm, n_ref=layout.n_uncracked, warm_start=warm_start)
    features = engine(disk, **layout.cases(), options=options, run=run)
    # --- end scale hook ---
    reference, _, cracked = layout.split(features)
    return SweepResult(depths=depths, locations=locations, seeds=seeds, crack_blade=int(crack_blade),
                       cracked=cracked, reference=reference, disk=disk, options=options,
                       detection_factor=float(detection_factor), warm_start=warm_start)
