"""The `bladejax` command line: the main job (`run`) and sweeps described in TOML files."""

import argparse
import dataclasses
import os
import sys
import time
import tomllib
from pathlib import Path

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
    g.add_argument("--transient-periods", type=int, help="excitation periods before the window "
                   "(default 50)")
    g.add_argument("--window-periods", type=int, help="periods in the steady window (default 16)")
    g.add_argument("--samples-per-period", type=int, help="samples per period (default 256)")
    g.add_argument("--solver", help="time integrator: IMEX (default) or a diffrax solver class "
                   "name such as Tsit5 or Dopri8; or HarmonicBalance (the periodic steady "
                   "state directly, default settings)")
    g.add_argument("--rtol", type=float, help="relative tolerance over the window (default "
                   "1e-3 with IMEX, 1e-6 with a diffrax solver)")
    g.add_argument("--chunk-size", type=int, help="cases per vmapped solve (default 64)")
    g.add_argument("--no-progress", action="store_true", help="hide the progress bar")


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
    _add_solve_flags(sw)
    _add_montecarlo_parser(sub)
    return parser


def _add_montecarlo_parser(sub) -> None:
    """Hook for the Monte Carlo subcommand (see _montecarlo.py); absent if not available."""
    try:
        from ._montecarlo import add_cli_parser
    except ImportError:
        return
    add_cli_parser(sub)


def disk_from_table(table: dict):
    """A Disk from a TOML table: Disk fields by name; laws as tables with a `type` key."""
    from . import _results
    from ._disk import Disk

    names = {f.name for f in dataclasses.fields(Disk)}
    kwargs = {}
    for key, value in table.items():
        if key not in names:
            raise ValueError(f"[disk] has no field {key!r}; allowed: {', '.join(sorted(names))}.")
        if isinstance(value, dict):
            value = dict(value)
            law = value.pop("type", None)
            if law not in _results._LAW_CLASSES:
                raise ValueError(f"[disk.{key}] type = {law!r}: allowed "
                                 f"{', '.join(sorted(_results._LAW_CLASSES))}.")
            value = _results._LAW_CLASSES[law](**value)
        kwargs[key] = value
    return Disk(**kwargs)


def _solve_kwargs(args, table: dict | None = None) -> dict:
    from ._solve import solver_named

    out = dict(table or {})
    for name in ("transient_periods", "window_periods", "samples_per_period", "solver", "rtol"):
        value = getattr(args, name)
        if value is not None:
            out[name] = value
    allowed = {"transient_periods", "window_periods", "samples_per_period", "solver", "rtol",
               "atol", "max_steps"}
    unknown = set(out) - allowed
    if unknown:
        raise ValueError(f"[solve] has unknown keys {sorted(unknown)}; allowed {sorted(allowed)}.")
    if "solver" in out:
        out["solver"] = solver_named(str(out["solver"]))
    return out


def _execute(disk, sweep_kwargs: dict, solve_kwargs: dict, out: Path, progress: bool) -> int:
    from ._plots import plot_sweep
    from ._sweep import sweep

    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    result = sweep(disk, progress=progress, **sweep_kwargs, **solve_kwargs)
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
    from ._disk import Disk

    sweep_kwargs = {"depths": [d * 1e-3 for d in args.depths_mm],
                    "locations": [v * 1e-3 for v in args.locations_mm],
                    "seeds": args.seeds, "crack_blade": args.crack_blade}
    if args.chunk_size is not None:
        sweep_kwargs["chunk_size"] = args.chunk_size
    return _execute(Disk(), sweep_kwargs, _solve_kwargs(args), args.out, not args.no_progress)


def _sweep_config(args) -> int:
    config = tomllib.loads(args.config.read_text())
    unknown = set(config) - {"disk", "sweep", "solve", "output"}
    if unknown:
        raise ValueError(f"{args.config}: unknown tables {sorted(unknown)}; allowed disk, sweep, "
                         "solve, output.")
    disk = disk_from_table(config.get("disk", {}))
    sweep_kwargs = dict(config.get("sweep", {}))
    allowed = {"depths", "locations", "seeds", "crack_blade", "chunk_size", "checkpoint_dir",
               "detection_factor"}
    if set(sweep_kwargs) - allowed or not {"depths", "locations"} <= set(sweep_kwargs):
        raise ValueError(f"{args.config}: [sweep] needs depths and locations (m) and may have "
                         f"{sorted(allowed)}; got {sorted(sweep_kwargs)}.")
    if args.chunk_size is not None:
        sweep_kwargs["chunk_size"] = args.chunk_size
    out = args.out or Path(config.get("output", {}).get(
        "folder", Path("bladejax-output") / args.config.stem))
    return _execute(disk, sweep_kwargs, _solve_kwargs(args, config.get("solve")), Path(out),
                    not args.no_progress)


def _expose_cores() -> None:
    """Expose every core this process may use as a JAX host device, so that a sweep's chunks
    are split over the cores (one case loop per device; bladejax._batch). Only effective before
    jax starts its CPU backend; an XLA_FLAGS that already sets the count is left alone."""
    flags = os.environ.get("XLA_FLAGS", "")
    if "xla_force_host_platform_device_count" not in flags:
        cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
        os.environ["XLA_FLAGS"] = f"{flags} --xla_force_host_platform_device_count={cores}".strip()


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    _expose_cores()
    import jax

    jax.config.update("jax_enable_x64", True)  # the physics needs float64
    handlers = {"run": _run, "sweep": _sweep_config}
    try:
        from ._montecarlo import run_cli as montecarlo_cli

        handlers["montecarlo"] = montecarlo_cli
    except ImportError:
        pass
    try:
        return handlers[args.command](args)
    except (ValueError, FileNotFoundError, tomllib.TOMLDecodeError) as err:
        print(f"bladejax {args.command}: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
