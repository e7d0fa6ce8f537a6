"""Sweeps over crack depth × crack location × mistuning seed, against uncracked references."""

import os
from functools import partial

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float, Int

from ._batch import run_cases
from ._disk import Crack, Disk, _host_bound
from ._features import Features, detection_indicator
from ._solve import SolveOptions
from ._validate import instance, integer, real, real_array
from ._warmstart import check_warm_start, run_warm


class SweepResult(eqx.Module):
    """Features of a grid of cracked cases and of the uncracked reference of every seed.

    Arrays of the cracked cases have leading axes (depth, location, seed): `amplitude` (…, N),
    `harmonics` (…, N, 5) for 1x…5x, `tenon_amplitude`, `tenon_harmonics`, `spectrum` (…, N,
    bins), `steadiness`, `status`, `num_steps`. `reference` holds the same for the uncracked disk
    of every seed (leading axis seed). Lengths in metres. Failed cases (status ≠ 0) give NaN
    changes; the others are unaffected.
    """

    depths: Float[Array, " depth"]
    locations: Float[Array, " location"]
    seeds: Int[Array, " seed"]
    crack_blade: int = eqx.field(static=True)
    cracked: Features
    reference: Features
    disk: Disk
    options: SolveOptions = eqx.field(static=True)
    detection_factor: float = eqx.field(default=2.0, static=True)

    amplitude = property(lambda self: self.cracked.amplitude)
    harmonics = property(lambda self: self.cracked.harmonics)
    tenon_amplitude = property(lambda self: self.cracked.tenon_amplitude)
    tenon_harmonics = property(lambda self: self.cracked.tenon_harmonics)
    spectrum = property(lambda self: self.cracked.spectrum)
    steadiness = property(lambda self: self.cracked.steadiness)
    status = property(lambda self: self.cracked.status)
    num_steps = property(lambda self: self.cracked.num_steps)

    @property
    def ok(self) -> np.ndarray:
        """True where the cracked case and its reference both solved, shape (depth, location,
        seed)."""
        return (np.asarray(self.cracked.status) == 0) & (np.asarray(self.reference.status) == 0)

    def _change(self, cracked, reference):
        delta = np.asarray(cracked) - np.asarray(reference)[None, None]
        ok = self.ok.reshape(self.ok.shape + (1,) * (delta.ndim - 3))
        return np.where(ok, delta, np.nan)

    @property
    def delta_amplitude(self) -> np.ndarray:
        """Cracked minus uncracked amplitude per blade (m), shape (depth, location, seed, N)."""
        return self._change(self.cracked.amplitude, self.reference.amplitude)

    @property
    def delta_harmonics(self) -> np.ndarray:
        """Cracked minus uncracked 1x…5x amplitudes (m), shape (depth, location, seed, N, 5)."""
        return self._change(self.cracked.harmonics, self.reference.harmonics)

    @property
    def detection_indicator(self) -> np.ndarray:
        """Largest 2x/1x ratio over the blades of each cracked case (-), (depth, location, seed)."""
        return np.where(self.ok, np.asarray(detection_indicator(self.cracked.harmonics)), np.nan)

    @property
    def reference_indicator(self) -> np.ndarray:
        """Largest 2x/1x ratio over the blades of each uncracked reference (-), shape (seed,)."""
        ok = np.asarray(self.reference.status) == 0
        return np.where(ok, np.asarray(detection_indicator(self.reference.harmonics)), np.nan)

    @property
    def detected(self) -> np.ndarray:
        """Crack flagged: indicator > `detection_factor` × the same disk's uncracked indicator."""
        return self.detection_indicator > self.detection_factor * self.reference_indicator

    @property
    def located_by_amplitude(self) -> np.ndarray:
        """Blade with the largest |change in amplitude|, (depth, location, seed); −1 if failed."""
        return _argmax_or_missing(np.abs(self.delta_amplitude))

    @property
    def located_by_1x(self) -> np.ndarray:
        """Blade with the largest |change in the 1x peak|, (depth, location, seed); −1 if failed."""
        return _argmax_or_missing(np.abs(self.delta_harmonics[..., 0]))

    def to_xarray(self):
        """A labelled xarray Dataset (dims depth, location, seed, blade, harmonic, order)."""
        from ._results import sweep_to_xarray

        return sweep_to_xarray(self)

    def save(self, path: str | os.PathLike) -> None:
        """Write the sweep to netCDF (`.nc`) or zarr (`.zarr`, needs zarr)."""
        from ._results import save_dataset

        save_dataset(self.to_xarray(), path)

    def summary(self) -> str:
        """A plain-text table: per case, crack detected? blade located (amplitude, 1x)?"""
        from ._results import summary_table

        return summary_table(self)


def _argmax_or_missing(values: np.ndarray) -> np.ndarray:
    bad = ~np.all(np.isfinite(values), axis=-1)
    return np.where(bad, -1, np.argmax(np.nan_to_num(values, nan=-np.inf), axis=-1))


def sweep(disk: Disk, *, depths, locations, seeds=(0,), crack_blade: int = 0,
          chunk_size: int = 64, progress: bool = True,
          checkpoint_dir: str | os.PathLike | None = None, recompute_stale: bool = False,
          detection_factor: float = 2.0,
          transient_periods: int = 50, window_periods: int = 16, samples_per_period: int = 256,
          solver=None, rtol: float | None = None, atol: float | None = None,
          max_steps: int = 2_000_000, devices=None, executor=None,
          warm_start: int | None = None) -> SweepResult:
    """Solve the grid crack depth × crack location × mistuning seed in one vmapped solve.

    Every seed's uncracked disk is solved too, as the reference the changes are measured
    against. All cases go through the same jitted, vmapped solve, in chunks of `chunk_size`.

    **Arguments:**

    - `disk`: the Disk. `depths`: crack depths a (m), each in [0, H). `locations`: distances
      l_c of the crack from the blade tip (m), each in [0, L]. `seeds`: mistuning seeds
      (integers ≥ 0). All three are batches: non-empty 1-D lists, tuples, ranges or arrays (a
      single number is refused: write `[1e-3]`).
    - `crack_blade`: index of the cracked blade, in [0, N).
    - `chunk_size`, `progress`, `checkpoint_dir`, `recompute_stale`: see `run_cases`
      (resumable when a folder is given).
    - `devices`, `executor`: where the chunks run (every local device by default; Dask
      workers with an executor): see `run_cases`.
    - `warm_start`: None (every case from rest), or k: each cracked case starts from its
      seed's uncracked disk at the end of its window and runs k transient periods (the
      references run `transient_periods` from rest, as always; `_warmstart.py`).
    - `detection_factor`: a crack is detected when the 2x indicator exceeds this factor times
      the same disk's uncracked indicator (-).
    - The rest: see `SolveOptions`.

    **Returns:** a `SweepResult`.
    """

    instance("disk", disk, Disk, "a bladejax.Disk")
    depths = real_array("depths", depths, "m", low=0.0, high=_host_bound(disk.thickness),
                        high_open=True, entry="Crack.depth")
    locations = real_array("locations", locations, "m", low=0.0, high=_host_bound(disk.length),
                           entry="Crack.location")
    seeds = real_array("seeds", seeds, low=0, integers=True)
    integer("crack_blade", crack_blade, low=0)
    Crack(blade=crack_blade).validate(disk)  # the bound against the disk, as simulate says it
    real("detection_factor", detection_factor, low=0.0, low_open=True)
    # chunk_size, progress, checkpoint_dir and recompute_stale are checked by run_cases, also
    # before anything is solved.
    options = SolveOptions(transient_periods, window_periods, samples_per_period, solver, rtol,
                           atol, max_steps)
    d, l_, s = np.meshgrid(depths, locations, seeds, indexing="ij")
    n_ref = seeds.size
    # References first: depth 0 is the intact blade exactly (ΔC = 0, k_c = k_i).
    all_depth = np.concatenate([np.zeros(n_ref), d.ravel()])
    all_loc = np.concatenate([np.zeros(n_ref), l_.ravel()])
    all_seed = np.concatenate([seeds, s.ravel()])
    blades = np.full(all_seed.shape, crack_blade)
    # --- scale hook: warm starts (_warmstart.py) ---
    warm_start = check_warm_start(warm_start)
    run = run_cases if warm_start is None else partial(run_warm, n_ref=n_ref,
                                                       warm_start=warm_start)
    features = run(disk, depths=all_depth, locations=all_loc, seeds=all_seed,
                   blades=blades, options=options, chunk_size=chunk_size,
                   progress=progress, checkpoint_dir=checkpoint_dir,
                   recompute_stale=recompute_stale, devices=devices, executor=executor)
    # --- end scale hook ---
    shape = d.shape
    reference = Features(**{k: getattr(features, k)[:n_ref] for k in Features.__dataclass_fields__})
    cracked = Features(**{k: getattr(features, k)[n_ref:].reshape(shape + getattr(features, k).shape[1:])
                          for k in Features.__dataclass_fields__})
    return SweepResult(depths=depths, locations=locations, seeds=seeds, crack_blade=int(crack_blade),
                       cracked=cracked, reference=reference, disk=disk, options=options,
                       detection_factor=float(detection_factor))
