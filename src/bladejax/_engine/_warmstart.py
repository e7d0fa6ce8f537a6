"""Warm starts: a cracked case starts from its seed's uncracked disk in steady state.

A sweep solves every seed's uncracked disk anyway (the reference of its changes). A crack only
perturbs the disk's stiffness a little, so the uncracked steady state is close to the cracked
one, and a cracked case started there needs fewer transient periods than one started from
rest. The state handed over is the reference's at the end of its window, t = (transient +
window) periods: a whole number of excitation periods (the forcing cos(ωt + φ) has period
T = 2π/ω), so the cracked case restarts at t = 0 in the same phase.

The reference's own features are unchanged (its solve is the cold one); its end state comes
with them (`Features.end_state`, the state on its window's orbit at a whole number of periods),
so each reference is solved once. A reference that failed hands on the state at rest (its
cracked cases then start cold).
"""

import dataclasses

import jax
import numpy as np

from .._model._disk import Disk
from ._run import Run, as_run
from ._solve import SolveOptions, zero_state
from .._status import Status
from .._solvers._steady import AbstractTimeIntegrator


def start_states(disk: Disk, reference) -> np.ndarray:
    """The warm starts the references' Features hand on: their end states (cases, 5, N), the
    state at rest for a reference that failed or has none (NaN)."""
    ends = np.asarray(reference.end_state)
    ok = (np.asarray(reference.status) == Status.OK) & np.all(np.isfinite(ends), axis=(1, 2))
    return np.where(ok[:, None, None], ends, zero_state(disk)[None])


def check_warm_start(value, options: SolveOptions) -> int | None:
    """`warm_start` of a sweep: None, or transient periods (an integer ≥ 0) with a time
    integration (the harmonic balance has no transient: refused here, before any solve)."""
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"warm_start = {value!r} ({type(value).__name__}) has the wrong type: "
                        "allowed None (every case from rest) or an integer >= 0 (transient "
                        "periods of a cracked case started from its seed's uncracked steady "
                        "state).")
    if value < 0:
        raise ValueError(f"warm_start = {value!r} is out of range: allowed None (every case "
                         "from rest) or an integer >= 0 (transient periods of a cracked case "
                         "started from its seed's uncracked steady state).")
    if not isinstance(options.solver, AbstractTimeIntegrator):
        raise ValueError(f"warm_start = {value!r} needs a time integration (IMEX or a diffrax "
                         f"solver): {type(options.solver).__name__} has no transient; allowed "
                         "warm_start=None with it.")
    return int(value)


def run_warm(disk: Disk, *, n_ref: int, depths, locations, seeds, blades,
             options: SolveOptions, warm_start: int, run: Run | None = None):
    """`run_cases` over a flat case list whose first `n_ref` cases are the references (depth
    0, one per seed): those from rest with `options`, then the others from their seed's
    reference end state with `warm_start` transient periods. Same order, same Features.
    With a checkpoint, each of the two runs keeps its chunks in a sub-folder of its own
    (`references`, `warm-<k>`)."""
    from ._batch import run_cases

    run = as_run(run)

    def within(name):
        checkpoint = None if run.checkpoint is None else run.checkpoint.within(name)
        return dataclasses.replace(run, checkpoint=checkpoint)

    seeds = np.asarray(seeds, dtype=np.int64)
    ref = run_cases(disk, depths=depths[:n_ref], locations=locations[:n_ref],
                    seeds=seeds[:n_ref], blades=blades[:n_ref], options=options,
                    run=within("references"))
    ends = start_states(disk, ref)
    row = {int(s): i for i, s in enumerate(seeds[:n_ref])}
    y0 = ends[[row[int(s)] for s in seeds[n_ref:]]]
    warm = SolveOptions(warm_start, options.window_periods, options.samples_per_period,
                        options.solver, options.rtol, options.atol, options.max_steps)
    cracked = run_cases(disk, depths=depths[n_ref:], locations=locations[n_ref:],
                        seeds=seeds[n_ref:], blades=blades[n_ref:], options=warm, y0=y0,
                        run=within(f"warm-{warm_start}"))
    return jax.tree.map(lambda a, b: np.concatenate([a, b], axis=0), ref, cracked)
