"""The `bladejax` command line: the main job (`run`), and sweeps, Monte Carlo studies and
identifications described in TOML files. The top of the package: it imports the library, nothing imports it."""

import argparse
import contextlib
import sys
import time
import tomllib
from pathlib import Path

import numpy as np

from ._config import TYPE, from_dict, from_name
from ._engine._checkpoint import Interrupted
from ._engine._devices import compilation_cache
from ._engine._run import Checkpoint, DaskExecutor, LocalDevices, Run
from ._model._disk import Disk
from ._files import writable_folder
from ._studies._identify import identify_crack, reading
from ._studies._montecarlo import montecarlo
from ._io._plots import plot_montecarlo, plot_sweep
from ._readings._sensors import sensor_from_table
from ._engine._solve import SOLVE_FIELDS, SolveOptions
from ._solvers._steady import AbstractSteadyStateSolver
from ._studies._surrogate import crack_surrogate, fit_surrogate
from ._studies._sweep import sweep
from ._validate import folder

DEFAULT_DEPTHS_MM = (0.5, 1.0, 1.5)
DEFAULT_LOCATIONS_MM = (35.0, 65.0, 85.0)


def _floats(text: str) -> list[float]:
    try:
        return [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a comma-separated list of numbers")


def _ints(text: str) -> list[int]:
    try:
        return [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a comma-separated list of integers")


def _add_solve_flags(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("time integration")
    g.add_argument("--transient-periods", type=int, help="period-map iterations at most "
                   "(PeriodicIMEX), or excitation periods before the window (IMEX, a diffrax "
                   "solver) (default 50)")
    g.add_argument("--window-periods", type=int, help="periods in the steady window (default 16)")
    g.add_argument("--samples-per-period", type=int, help="samples per period (default 256)")
    g.add_argument("--solver", help="IMEX (default: plain transient and window), PeriodicIMEX "
                   "(the periodic orbit by the accelerated period map, certified) or a diffrax "
                   "solver class name such as Tsit5 or Dopri8; or HarmonicBalance (the "
                   "periodic steady state directly, default settings)")
    g.add_argument("--rtol", type=float, help="relative tolerance over the window (default "
                   "3e-4 with PeriodicIMEX and IMEX, 1e-6 with a diffrax solver)")
    g.add_argument("--chunk-size", type=int, help="cases per vmapped solve (default 64)")
    g.add_argument("--no-progress", action="store_true", help="hide the progress bar")


# --- scale hook: where a study runs (_devices.py, _executor.py) ---
def _add_scale_flags(p: argparse.ArgumentParser, executor: bool = True) -> None:
    g = p.add_argument_group("where it runs")
    g.add_argument("--devices", type=int, metavar="N", help="local devices every chunk is split "
                   "over (default: every core of this process, or of each Dask worker)")
    g.add_argument("--no-compile-cache", action="store_true", help="do not use the per-user "
                   "persistent compilation cache (also: BLADEJAX_NO_COMPILE_CACHE=1)")
    if executor:
        x = g.add_mutually_exclusive_group()
        x.add_argument("--scheduler", metavar="ADDRESS", help="run the chunks as tasks on the "
                       "Dask cluster of this scheduler (e.g. tcp://10.0.0.5:8786); needs "
                       "bladejax[dask]")
        x.add_argument("--workers", type=int, metavar="N", help="run the chunks on a local Dask "
                       "cluster of N worker processes (each with its share of the cores)")


@contextlib.contextmanager
def _executor(args):
    """The executor the flags ask for (--devices, --scheduler, --workers): `LocalDevices`, or a
    `DaskExecutor`; a --workers cluster lives as long as the study."""
    if getattr(args, "no_compile_cache", False):
        compilation_cache(False)
    devices = getattr(args, "devices", None)
    if getattr(args, "scheduler", None) is not None:
        yield DaskExecutor(args.scheduler, devices_per_worker=devices)
        return
    if getattr(args, "workers", None) is None:
        yield LocalDevices(devices)
        return
    from ._engine._executor import local_cluster

    client = local_cluster(args.workers, devices)
    try:
        yield DaskExecutor(client, devices_per_worker=devices)
    finally:
        cluster = client.cluster
        client.close()
        cluster.close()


def _run_of(args, table: dict) -> Run:
    """The one map from the command line to a `Run`: the study table's `chunk_size` and
    `checkpoint_dir` (taken out of `table`), with --chunk-size, --no-progress,
    --recompute-stale and the executor of the flags (`_executor`) over them."""
    chunk_size = table.pop("chunk_size", 64)
    checkpoint_dir = table.pop("checkpoint_dir", None)
    if getattr(args, "chunk_size", None) is not None:
        chunk_size = args.chunk_size
    checkpoint = None if folder("checkpoint_dir", checkpoint_dir) is None else Checkpoint(
        checkpoint_dir, recompute_stale=bool(getattr(args, "recompute_stale", False)))
    return Run(chunk_size=chunk_size, progress=not getattr(args, "no_progress", False),
               executor=getattr(args, "executor", None) or LocalDevices(),
               checkpoint=checkpoint)


# --- end scale hook ---


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="bladejax",
        description="Simulate cracked, mistuned bladed disks with tenon friction and shroud "
                    "contact, and extract the vibration features that reveal a breathing crack "
                    "(MODEL.md). Results are written as netCDF with PNG figures.")
    sub = parser.add_subparsers(dest="command", required=True)

    run = sub.add_parser(
        "run", help="the main job: a default crack sweep on the Table 1 disk",
        description="Sweep crack depth x location in blade 0 (index 0 = the paper's blade 1) of "
                    "the Table 1 disk, against the uncracked disk of the same mistuning seed; "
                    "write results.nc, figures and summary.txt into --out and print whether each "
                    "crack is detected (2x criterion) and located (largest change in amplitude "
                    "and in 1x).")
    run.add_argument("--out", type=Path, default=Path("bladejax-output"),
                     help="output folder (default ./bladejax-output)")
    run.add_argument("--depths-mm", type=_floats, default=list(DEFAULT_DEPTHS_MM),
                     help="crack depths a in mm, comma-separated (default 0.5,1.0,1.5)")
    run.add_argument("--locations-mm", type=_floats, default=list(DEFAULT_LOCATIONS_MM),
                     help="crack distances from the blade tip l_c in mm (default 35,65,85)")
    run.add_argument("--seeds", type=_ints, default=[0], help="mistuning seeds (default 0)")
    run.add_argument("--crack-blade", type=int, default=0, help="cracked blade index (default 0)")
    _add_solve_flags(run)
    _add_scale_flags(run, executor=False)

    sw = sub.add_parser(
        "sweep", help="run a sweep described in a TOML file (see sweeps/*.toml)",
        description="Run the sweep of a TOML file with tables [disk] (Disk fields, SI units; "
                    "laws as sub-tables with a 'type' key, e.g. [disk.shroud_law] type = "
                    "\"MemorylessFriction\"), [sweep] (depths and locations in m, seeds, "
                    "crack_blade, chunk_size, checkpoint_dir) and [solve] (transient_periods, "
                    "window_periods, samples_per_period, rtol, atol, max_steps).")
    sw.add_argument("config", type=Path, help="the TOML file")
    sw.add_argument("--out", type=Path, help="output folder (default: [output] folder of the "
                    "config, else ./bladejax-output/<config name>)")
    sw.add_argument("--recompute-stale", action="store_true", help="solve again, in the same "
                    "checkpoint_dir, the chunks that other code (another bladejax version or "
                    "source) wrote there (default: refuse such a folder)")
    _add_solve_flags(sw)
    _add_scale_flags(sw)
    _add_montecarlo_parser(sub)
    _add_scale_flags(sub.choices["montecarlo"])
    idf = sub.add_parser(
        "identify", help="which blade is cracked, its stiffness loss and where (TOML file)",
        description="Identify the cracked blade, its stiffness loss and the depth x location "
                    "region of the crack from a baseline and a current reading (issue 27). "
                    "Tables: [disk], [solve] (the readings' window), [surrogate] (file = a "
                    "sweep written by bladejax for fit_surrogate, or n_nodes, small_losses, "
                    "n_seeds, max_depth to build one, saved as surrogate_sweep.nc in the output "
                    "folder), [identify] (baseline and current: {file, seed_index} for a "
                    "sweep's reference, plus depth_index and location_index for a cracked "
                    "case; a Monte Carlo file takes sensor_index and realisation; features, "
                    "prior_no_crack, model_error), or [simulate] (seed, blade, depth, "
                    "location (m), noise_seed) with [sensor] (as [[sensors]] of montecarlo) "
                    "to read a "
                    "simulated case; [output] folder. Prints the verdict, writes "
                    "identification.txt and misfit.png.")
    idf.add_argument("config", type=Path, help="the TOML file")
    idf.add_argument("--out", type=Path, help="output folder (default: [output] folder of the "
                     "config, else ./bladejax-output/<config name>)")
    idf.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    rs = sub.add_parser(
        "response", help="forced-response curves by harmonic balance continuation (see "
                         "sweeps/response.toml)",
        description="Trace the forced-response curve of a TOML file's disk through a frequency "
                    "or speed range (bladejax.frequency_response): tables [disk], [response] "
                    "(frequency_range in Hz or rpm_range in rev/min, seed, step, min_step, "
                    "max_step, max_turn, max_points, target_iterations, max_iterations, "
                    "stability), [crack] (blade, depth, location in m: adds the cracked "
                    "curve), [harmonic_balance] (HarmonicBalance fields) and [output] folder. "
                    "Writes healthy.nc (and cracked.nc), figures/response.png and summary.txt.")
    rs.add_argument("config", type=Path, help="the TOML file")
    rs.add_argument("--out", type=Path, help="output folder (default: [output] folder of the "
                    "config, else ./bladejax-output/<config name>)")
    return parser


def table_of(config: dict, name: str, source: str = "config") -> dict:
    """The TOML table `name` of a parsed config ({} if absent); a TypeError if it is not a table
    (e.g. `disk = 5` instead of `[disk]`)."""
    value = config.get(name, {})
    if not isinstance(value, dict):
        raise TypeError(f"{source}: {name} = {value!r} ({type(value).__name__}) has the wrong "
                        f"type: allowed a table [{name}].")
    return dict(value)


def disk_from_table(table: dict):
    """A Disk from a TOML table (`_config.from_dict`): Disk fields by name; laws as tables with
    a `type` key. Every value is checked by `Disk` itself (type and range)."""
    return from_dict({TYPE: "Disk", **table}, Disk, where="[disk]")


def _solve_table(table: dict, source: str | None = None) -> dict:
    """The SolveOptions fields of a [solve] table, the solver by name."""
    unknown = set(table) - set(SOLVE_FIELDS)
    if unknown:
        raise ValueError(f"{source + ': ' if source else ''}[solve] has unknown keys "
                         f"{sorted(unknown)}; allowed {sorted(SOLVE_FIELDS)}.")
    if "solver" in table:
        table = {**table, "solver": solver_from_name(table["solver"])}
    return table


def _solve_options(args, table: dict | None = None) -> SolveOptions:
    """The SolveOptions of a [solve] table with the command line's flags over it."""
    out = dict(table or {})
    for name in ("transient_periods", "window_periods", "samples_per_period", "solver", "rtol"):
        value = getattr(args, name)
        if value is not None:
            out[name] = value
    return SolveOptions(**_solve_table(out))


def solver_from_name(name):
    """The solver a config or flag names ("IMEX", "Tsit5", ...); a non-string is a TypeError."""
    if not isinstance(name, str):
        raise TypeError(f"[solve] solver = {name!r} ({type(name).__name__}) has the wrong type: "
                        "allowed a solver name such as 'IMEX', 'Tsit5' or 'Dopri8'.")
    return from_name(name, AbstractSteadyStateSolver, what="solver")


def output_folder(config: dict, args, source: str) -> Path:
    """The output folder: --out, else the config's [output] folder, else
    ./bladejax-output/<config name>. It is checked writable before anything is solved."""
    output = table_of(config, "output", source)
    if set(output) - {"folder"}:
        raise ValueError(f"{source}: [output] has unknown keys {sorted(set(output) - {'folder'})}"
                         "; allowed ['folder'].")
    out = args.out or folder("[output] folder", output.get("folder")) or (
        Path("bladejax-output") / Path(args.config).stem)
    return writable_folder(out, "output folder")


def _execute(disk, sweep_kwargs: dict, options: SolveOptions, out: Path, run: Run) -> int:
    writable_folder(out, "output folder")  # refused now, not after the solve
    t0 = time.perf_counter()
    result = sweep(disk, **sweep_kwargs, options=options, run=run)
    elapsed = time.perf_counter() - t0
    result.save(out / "results.nc")
    figures = plot_sweep(result, out / "figures")
    table = result.summary()
    n_cases = result.depths.size * result.locations.size * result.seeds.size + result.seeds.size
    failed = int((~result.ok).sum())
    (out / "summary.txt").write_text(table + "\n")
    print(table)
    print(f"\n{n_cases} cases solved in {elapsed:.1f} s; {failed} failed. "
          f"Results: {out / 'results.nc'}; figures: {len(figures)} PNG in {out / 'figures'}.")
    return 1 if failed else 0


def _run(args) -> int:
    sweep_kwargs = {"depths": [d * 1e-3 for d in args.depths_mm],
                    "locations": [v * 1e-3 for v in args.locations_mm],
                    "seeds": args.seeds, "crack_blade": args.crack_blade}
    return _execute(Disk(), sweep_kwargs, _solve_options(args), args.out, _run_of(args, {}))


def _sweep_config(args) -> int:
    source = str(args.config)
    config = tomllib.loads(args.config.read_text())
    unknown = set(config) - {"disk", "sweep", "solve", "output"}
    if unknown:
        raise ValueError(f"{source}: unknown tables {sorted(unknown)}; allowed disk, sweep, "
                         "solve, output.")
    disk = disk_from_table(table_of(config, "disk", source))
    sweep_kwargs = table_of(config, "sweep", source)
    allowed = {"depths", "locations", "seeds", "crack_blade", "chunk_size", "checkpoint_dir",
               "detection_factor"}
    if set(sweep_kwargs) - allowed or not {"depths", "locations"} <= set(sweep_kwargs):
        raise ValueError(f"{source}: [sweep] needs depths and locations (m) and may have "
                         f"{sorted(allowed)}; got {sorted(sweep_kwargs)}.")
    run = _run_of(args, sweep_kwargs)
    options = _solve_options(args, table_of(config, "solve", source))
    return _execute(disk, sweep_kwargs, options, output_folder(config, args, source), run)


# ---- bladejax montecarlo CONFIG.toml ---------------------------------------------------------

_MONTECARLO_KEYS = {"depths", "locations", "n_seeds", "base_seed", "crack_blade",
                    "random_blade", "blade_seed", "n_healthy", "noise_seed",
                    "false_alarm_target", "threshold", "detection_factor", "pod_link",
                    "chunk_size", "checkpoint_dir"}


def _add_montecarlo_parser(sub) -> None:
    """Add the `montecarlo` subcommand to the `bladejax` argparse subparsers."""
    p = sub.add_parser(
        "montecarlo", help="run a Monte Carlo mistuning study described in a TOML file "
                           "(see sweeps/montecarlo.toml)",
        description="Run the Monte Carlo study of a TOML file: tables [disk] (Disk fields, SI), "
                    "[montecarlo] (depths and locations in m, n_seeds, base_seed, crack_blade or "
                    "random_blade + blade_seed, n_healthy, noise_seed, false_alarm_target or "
                    "threshold, detection_factor, pod_link, chunk_size, checkpoint_dir), "
                    "[[sensors]] (type = exact | white_noise (std m) | tip_timing (probes or "
                    "probe_angles, std, n_harmonics)), [solve] and [output] folder. Writes "
                    "results.nc, summary.txt and figures into the output folder. Rerun the same "
                    "command to resume an interrupted study (with checkpoint_dir).")
    p.add_argument("config", type=Path, help="the TOML file")
    p.add_argument("--out", type=Path, help="output folder (default: [output] folder of the "
                   "config, else ./bladejax-output/<config name>)")
    p.add_argument("--chunk-size", type=int, help="cases per vmapped solve (overrides config)")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    p.add_argument("--recompute-stale", action="store_true", help="solve again, in the same "
                   "checkpoint_dir, the chunks that other code (another bladejax version or "
                   "source) wrote there (default: refuse such a folder)")


def montecarlo_kwargs(config: dict, source: str = "config") -> tuple:
    """(disk, keyword arguments of `montecarlo`) from a parsed TOML config."""
    unknown = set(config) - {"disk", "montecarlo", "sensors", "solve", "output"}
    if unknown:
        raise ValueError(f"{source}: unknown tables {sorted(unknown)}; allowed disk, montecarlo, "
                         "sensors, solve, output.")
    disk = disk_from_table(table_of(config, "disk", source))
    study = table_of(config, "montecarlo", source)
    bad = set(study) - _MONTECARLO_KEYS
    if bad or not {"depths", "locations", "n_seeds"} <= set(study):
        raise ValueError(f"{source}: [montecarlo] needs depths and locations (m) and n_seeds and "
                         f"may have {sorted(_MONTECARLO_KEYS)}; got {sorted(study)}.")
    solve = _solve_table(table_of(config, "solve", source), source)
    sensors = config.get("sensors")
    if sensors is not None:
        if (not isinstance(sensors, list) or not sensors
                or not all(isinstance(t, dict) for t in sensors)):
            raise TypeError(f"{source}: sensors = {sensors!r} has the wrong type: allowed an "
                            "array of tables [[sensors]].")
        study["sensors"] = [sensor_from_table(t) for t in sensors]
    return disk, {**study, "options": SolveOptions(**solve)}


def _montecarlo_config(args) -> int:
    """The `bladejax montecarlo CONFIG.toml` command; returns the exit code."""
    config = tomllib.loads(Path(args.config).read_text())
    disk, kwargs = montecarlo_kwargs(config, str(args.config))
    run = _run_of(args, kwargs)
    out = output_folder(config, args, str(args.config))  # writable, checked before the solve
    t0 = time.perf_counter()
    result = montecarlo(disk, **kwargs, run=run)
    elapsed = time.perf_counter() - t0
    result.save(out / "results.nc")
    figures = plot_montecarlo(result, out / "figures")
    table = result.summary()
    (out / "summary.txt").write_text(table + "\n")
    print(table)
    n_cases = (result.n_realisations * (1 + np.asarray(result.depths).size
                                        * np.asarray(result.locations).size)
               + np.asarray(result.healthy_seeds).size)
    print(f"\n{n_cases} cases solved in {elapsed:.1f} s; {result.n_failed} failed. "
          f"Results: {out / 'results.nc'}; figures: {len(figures)} PNG in {out / 'figures'}.",
          file=sys.stdout)
    return 1 if result.n_failed else 0


_READING_KEYS = {"file", "seed_index", "depth_index", "location_index", "sensor_index",
                 "realisation"}


def _file_reading(label: str, spec, disk, source: str):
    """A reading from a results file written by bladejax: a sweep's reference of `seed_index`
    (a cracked case with `depth_index` and `location_index`), or a Monte Carlo study's of
    `sensor_index` and `realisation` (read by that sensor)."""
    from ._io._results import MonteCarloResult, load

    if not isinstance(spec, dict) or "file" not in spec or set(spec) - _READING_KEYS:
        raise ValueError(f"{source}: [identify] {label} = {spec!r}: allowed a table with "
                         f"file and some of {sorted(_READING_KEYS - {'file'})}.")
    res = load(Path(spec["file"]))
    cracked = "depth_index" in spec or "location_index" in spec
    at = (spec.get("depth_index", 0), spec.get("location_index", 0))
    if isinstance(res, MonteCarloResult):
        s, r = spec.get("sensor_index", 0), spec.get("realisation", 0)
        f = res.cracked if cracked else res.reference
        idx = (s,) + (at if cracked else ()) + (r,)
        return reading(label, (np.asarray(f.amplitude)[idx], np.asarray(f.harmonics)[idx]),
                       disk, res.sensors[s])
    f = res.cracked if cracked else res.reference
    idx = (at if cracked else ()) + (spec.get("seed_index", 0),)
    return reading(label, (np.asarray(f.amplitude)[idx], np.asarray(f.harmonics)[idx]), disk)


def _identify_config(args) -> int:
    """The `bladejax identify CONFIG.toml` command; returns the exit code."""
    import jax

    from ._model._disk import Crack
    from ._engine._simulate import simulate

    source = str(args.config)
    config = tomllib.loads(Path(args.config).read_text())
    unknown = set(config) - {"disk", "solve", "surrogate", "identify", "simulate", "sensor",
                             "output"}
    if unknown:
        raise ValueError(f"{source}: unknown tables {sorted(unknown)}; allowed disk, solve, "
                         "surrogate, identify, simulate, sensor, output.")
    disk = disk_from_table(table_of(config, "disk", source))
    options = SolveOptions(**_solve_table(table_of(config, "solve", source), source))
    out = output_folder(config, args, source)
    built = table_of(config, "surrogate", source)
    if set(built) - {"file", "n_nodes", "small_losses", "n_seeds", "max_depth"}:
        raise ValueError(f"{source}: [surrogate] allows file, or n_nodes, small_losses, "
                         f"n_seeds, max_depth; got {sorted(built)}.")
    if "small_losses" in built:
        built["small_losses"] = tuple(built["small_losses"])
    ident = table_of(config, "identify", source)
    if set(ident) - {"baseline", "current", "features", "prior_no_crack", "model_error"}:
        raise ValueError(f"{source}: [identify] allows baseline, current, features, "
                         f"prior_no_crack, model_error; got {sorted(ident)}.")
    sim = table_of(config, "simulate", source)
    if bool(sim) == ("baseline" in ident or "current" in ident):
        raise ValueError(f"{source}: give [identify] baseline and current (files), or a "
                         "[simulate] table, not both and not neither.")
    t0 = time.perf_counter()
    if "file" in built:
        from ._io._results import load

        surrogate = fit_surrogate(load(Path(built["file"])))
    elif (out / "surrogate_sweep.nc").exists():
        from ._io._results import load

        surrogate = fit_surrogate(load(out / "surrogate_sweep.nc"))
    else:
        surrogate = crack_surrogate(disk, options=options, run=_run_of(args, {}), **built)
        surrogate.sweep.save(out / "surrogate_sweep.nc")
    precompute = time.perf_counter() - t0
    truth = None
    if sim:
        if set(sim) - {"seed", "blade", "depth", "location", "noise_seed"}:
            raise ValueError(f"{source}: [simulate] allows seed, blade, depth, location, "
                             f"noise_seed; got {sorted(sim)}.")
        sensor = sensor_from_table(table_of(config, "sensor", source) or {TYPE: "exact"})
        sensor.check(disk, options)
        crack = Crack(blade=sim.get("blade", 0), depth=sim.get("depth", 1.3e-3),
                      location=sim.get("location", 0.065))
        seed = sim.get("seed", 0)
        key = jax.random.PRNGKey(sim.get("noise_seed", 0))
        readings = []
        for i, c in enumerate((None, crack)):
            res = simulate(disk, c, seed=seed, options=options)
            amp, harm, *_ = sensor.measure(res.blade_displacement, res.tenon_displacement,
                                           jax.random.fold_in(key, i), period=disk.period,
                                           options=options, engine_order=disk.engine_order)
            readings.append(reading(("baseline", "current")[i], (amp, harm), disk, sensor))
        base, cur = readings
        truth = (crack.depth, crack.location)
        print(f"simulated: seed {seed}, crack in blade {crack.blade}, depth "
              f"{crack.depth * 1e3:g} mm at {crack.location * 1e3:g} mm, read by "
              f"{sensor.label}")
    else:
        if "baseline" not in ident or "current" not in ident:
            raise ValueError(f"{source}: [identify] needs both baseline and current.")
        base = _file_reading("baseline", ident["baseline"], disk, source)
        cur = _file_reading("current", ident["current"], disk, source)
    kwargs = {k: (tuple(v) if k == "features" else v) for k, v in ident.items()
              if k in ("features", "prior_no_crack", "model_error")}
    t1 = time.perf_counter()
    result = identify_crack(disk, base, cur, surrogate=surrogate, **kwargs)
    elapsed = time.perf_counter() - t1
    text = result.summary()
    (out / "identification.txt").write_text(text + "\n")
    result.figure(truth=truth).savefig(out / "misfit.png", dpi=120, bbox_inches="tight")
    print(text)
    print(f"\nsurrogate: {surrogate.n_seeds} seeds x {surrogate.flexibility.size} nodes "
          f"({precompute:.1f} s); identification {elapsed:.2f} s. Written: "
          f"{out / 'identification.txt'}, {out / 'misfit.png'}.")
    return 0
_RESPONSE_KEYS = {"frequency_range", "rpm_range", "seed", "step", "min_step", "max_step",
                  "max_turn", "max_points", "target_iterations", "max_iterations", "stability"}


def response_kwargs(config: dict, source: str = "config") -> tuple:
    """(disk, crack or None, keyword arguments of `frequency_response`) from a parsed TOML
    config."""
    unknown = set(config) - {"disk", "response", "crack", "harmonic_balance", "output"}
    if unknown:
        raise ValueError(f"{source}: unknown tables {sorted(unknown)}; allowed disk, response, "
                         "crack, harmonic_balance, output.")
    disk = disk_from_table(table_of(config, "disk", source))
    study = table_of(config, "response", source)
    bad = set(study) - _RESPONSE_KEYS
    if bad:
        raise ValueError(f"{source}: [response] has unknown keys {sorted(bad)}; allowed "
                         f"{sorted(_RESPONSE_KEYS)}.")
    for key in ("frequency_range", "rpm_range"):
        if key in study:
            study[key] = tuple(study[key]) if isinstance(study[key], list) else study[key]
    crack_table = table_of(config, "crack", source)
    crack = from_dict({TYPE: "Crack", **crack_table}, where="[crack]") if crack_table else None
    solver = from_dict({TYPE: "HarmonicBalance", **table_of(config, "harmonic_balance", source)},
                       where=f"{source}: [harmonic_balance]")
    return disk, crack, {**study, "solver": solver}


def _response_config(args) -> int:
    """The `bladejax response CONFIG.toml` command; returns the exit code (1 if a curve
    did not reach its range)."""
    from ._io._plots import plot_response
    from ._studies._response import frequency_response, summary

    config = tomllib.loads(Path(args.config).read_text())
    disk, crack, kwargs = response_kwargs(config, str(args.config))
    out = output_folder(config, args, str(args.config))
    t0 = time.perf_counter()
    curves = {"healthy": frequency_response(disk, None, **kwargs)}
    if crack is not None:
        curves["cracked"] = frequency_response(disk, crack, **kwargs)
    elapsed = time.perf_counter() - t0
    for name, curve in curves.items():
        curve.to_netcdf(out / f"{name}.nc")
    figures = plot_response(curves, out / "figures")
    table = "\n".join(summary(curve, name) for name, curve in curves.items())
    (out / "summary.txt").write_text(table + "\n")
    print(table)
    print(f"\n{len(curves)} curve(s) traced in {elapsed:.1f} s. Results: "
          f"{', '.join(str(out / f'{n}.nc') for n in curves)}; figure: {figures[0]}.")
    return 0 if all(c.stop == "range reached" for c in curves.values()) else 1


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    # `import bladejax` (this package) has exposed every core as a jax device (_devices.py).
    import jax

    jax.config.update("jax_enable_x64", True)  # the physics needs float64
    handlers = {"run": _run, "sweep": _sweep_config, "montecarlo": _montecarlo_config,
                "identify": _identify_config, "response": _response_config}
    try:
        with _executor(args) as args.executor:  # scale hook
            return handlers[args.command](args)
    except Interrupted as err:  # SIGTERM: the finished chunks are kept
        print(f"bladejax {args.command}: {err}", file=sys.stderr)
        return 128 + 15  # the shell's code for a process ended by SIGTERM
    except (ValueError, TypeError, OSError, ImportError, tomllib.TOMLDecodeError) as err:
        # bad input, a folder that cannot be written, a full disk: the message says what to do
        print(f"bladejax {args.command}: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
