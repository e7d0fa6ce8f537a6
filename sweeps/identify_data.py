"""The data of the identification study (docs/identification.md, issue 27): the surrogate's
sweep and the Monte Carlo disks, solved once and stored in FOLDER.

    python sweeps/identify_data.py FOLDER [--disks 200] [--seeds 96] [--nodes 7]

- FOLDER/surrogate_sweep.nc: the sweep `crack_surrogate` fits (Table 1 disk, crack in blade 0
  at l_c = L, `--nodes` equally spaced ΔC nodes and the small-loss ones, `--seeds` mistuned
  disks, seeds 1000 ...; the defaults are `crack_surrogate`'s: 960 solves).
- FOLDER/disks.npz: `--disks` mistuned disks (seeds 5000 ...), each with a crack in a random
  blade, of a depth uniform in (0, 0.6 H] and a location uniform in [0.1 L, L] (numpy
  default_rng(27)), and its uncracked reference; every window read by three sensors (exact,
  white noise 5 um, tip timing 12 probes 5 um), twice with independent noise (draws 0, 1).
Both use the default SolveOptions. Checkpointed in FOLDER/chunks*, so a rerun resumes.
"""

import argparse
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)
import numpy as np  # noqa: E402

import bladejax as bj  # noqa: E402
from bladejax._engine._batch import run_cases  # noqa: E402
from bladejax._studies._surrogate import DEFAULT_DEPTH_FRACTION, crack_surrogate  # noqa: E402

SENSORS = (bj.ExactSensor(), bj.WhiteNoise(5e-6), bj.TipTiming.equally_spaced(12, std=5e-6))


def main():
    p = argparse.ArgumentParser()
    p.add_argument("folder")
    p.add_argument("--disks", type=int, default=200)
    p.add_argument("--seeds", type=int, default=None, help="default: crack_surrogate's (8N)")
    p.add_argument("--nodes", type=int, default=7)
    p.add_argument("--chunk-size", type=int, default=16)
    args = p.parse_args()
    out = Path(args.folder)
    out.mkdir(parents=True, exist_ok=True)
    disk = bj.Disk()
    options = bj.SolveOptions()
    if not (out / "surrogate_sweep.nc").exists():
        t = time.perf_counter()
        s = crack_surrogate(disk, n_nodes=args.nodes, n_seeds=args.seeds, options=options,
                            run=bj.Run(chunk_size=args.chunk_size))
        s.sweep.save(out / "surrogate_sweep.nc")
        print(f"surrogate sweep: {s.n_seeds} seeds x {s.flexibility.size} nodes in "
              f"{time.perf_counter() - t:.1f} s", flush=True)
    rng = np.random.default_rng(27)
    n = args.disks
    blades = rng.integers(0, disk.n_blades, n)
    depths = rng.uniform(0.0, DEFAULT_DEPTH_FRACTION * disk.thickness, n)
    locations = rng.uniform(0.1 * disk.length, disk.length, n)
    seeds = 5000 + np.arange(n)
    panel = bj.SensorPanel(sensors=SENSORS, engine_order=disk.engine_order)
    t = time.perf_counter()
    feats = run_cases(disk, depths=np.concatenate([np.zeros(n), depths]),
                      locations=np.concatenate([np.zeros(n), locations]),
                      seeds=np.concatenate([seeds, seeds]),
                      blades=np.concatenate([np.zeros(n, np.int64), blades]), options=options,
                      measurement=panel, measurement_seed=27,
                      run=bj.Run(chunk_size=args.chunk_size,
                                 checkpoint=bj.Checkpoint(out / "chunks_disks")))
    print(f"Monte Carlo disks: {2 * n} cases in {time.perf_counter() - t:.1f} s", flush=True)
    np.savez(out / "disks.npz", blades=blades, depths=depths, locations=locations, seeds=seeds,
             amplitude=np.asarray(feats.amplitude), harmonics=np.asarray(feats.harmonics),
             status=np.asarray(feats.status), sensors=np.array([s.label for s in SENSORS]))


if __name__ == "__main__":
    main()
