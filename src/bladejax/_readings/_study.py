"""The layer shared by the studies (`sweep`, `montecarlo`): the flat case list and the per-case
bookkeeping (MODEL.md §7).

A study is a grid of cracked cases (crack depth × crack location × realisation), each measured
against the uncracked disk of the same realisation. Realisation r has the mistuning seed
`seeds[r]` and the cracked blade `blades[r]`. The batch engine (`run_cases`) gets one flat case
list: the uncracked references first (one per realisation: depth 0, the intact blade exactly),
then any extra uncracked disks (`extra_seeds`, blade 0: the Monte Carlo hold-out disks), then the
cracked cases in (depth, location, realisation) order. `CaseLayout` builds that list and splits
the features back; the helpers below are the per-case arithmetic both studies share.
"""

import equinox as eqx
import numpy as np

from .._solvers._features import Features

FEATURE_FIELDS = tuple(Features.__dataclass_fields__)


class CaseLayout(eqx.Module):
    """The flat case list of a study (see the module docstring); all arrays numpy.

    **Arguments:** `depths` (m), `locations` (m): the cracked grid's axes; `seeds`, `blades`:
    per realisation; `extra_seeds`: extra uncracked disks after the references (may be empty).
    """

    depths: np.ndarray
    locations: np.ndarray
    seeds: np.ndarray
    blades: np.ndarray
    extra_seeds: np.ndarray

    @property
    def n_uncracked(self) -> int:
        """References and extra uncracked disks: the first cases of the list."""
        return self.seeds.size + self.extra_seeds.size

    @property
    def grid_shape(self) -> tuple[int, int, int]:
        """(depth, location, realisation): the leading axes of the cracked cases."""
        return (self.depths.size, self.locations.size, self.seeds.size)

    def cases(self) -> dict:
        """The keyword arguments `depths`, `locations`, `seeds`, `blades` of `run_cases`."""
        d, l_, r = np.meshgrid(self.depths, self.locations, np.arange(self.seeds.size),
                               indexing="ij")
        r = r.ravel()
        zeros = np.zeros(self.n_uncracked)
        return {"depths": np.concatenate([zeros, d.ravel()]),
                "locations": np.concatenate([zeros, l_.ravel()]),
                "seeds": np.concatenate([self.seeds, self.extra_seeds, self.seeds[r]]),
                "blades": np.concatenate([self.blades, np.zeros(self.extra_seeds.size,
                                                                   self.blades.dtype),
                                          self.blades[r]])}

    def split(self, features: Features) -> tuple[Features, Features, Features]:
        """(references (realisation, …), extra (extra, …), cracked (depth, location,
        realisation, …)) of features with a leading case axis (numpy)."""
        n_r, n_u = self.seeds.size, self.n_uncracked

        def part(lo, hi, shape):
            return Features(**{k: (lambda a: a[lo:hi].reshape(shape + a.shape[1:]))(
                np.asarray(getattr(features, k))) for k in FEATURE_FIELDS})

        return (part(0, n_r, (n_r,)), part(n_r, n_u, (self.extra_seeds.size,)),
                part(n_u, None, self.grid_shape))


def indicator(harmonics) -> np.ndarray:
    """The 2x indicator on the host: the largest 2x/1x ratio over the blades (-), NaN-safe
    (`detection_indicator` in numpy)."""
    harmonics = np.asarray(harmonics, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.max(harmonics[..., 1] / harmonics[..., 0], axis=-1)


def located(change) -> np.ndarray:
    """The blade with the largest |change| (last axis), −1 where any blade's change is not
    finite (a failed case)."""
    change = np.abs(np.asarray(change))
    bad = ~np.all(np.isfinite(change), axis=-1)
    return np.where(bad, -1, np.argmax(np.nan_to_num(change, nan=-np.inf), axis=-1))


def rate(flags, ok, axis: int = -1) -> np.ndarray:
    """Fraction of the `ok` cases that are flagged, along `axis`; NaN where none is ok."""
    flags = np.asarray(flags, bool) & ok
    n = ok.sum(axis=axis)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, flags.sum(axis=axis) / np.maximum(n, 1), np.nan)


def masked(values, ok) -> np.ndarray:
    """`values` where `ok` (broadcast over trailing axes), NaN elsewhere."""
    values = np.asarray(values)
    ok = np.asarray(ok).reshape(np.shape(ok) + (1,) * (values.ndim - np.ndim(ok)))
    return np.where(ok, values, np.nan)
