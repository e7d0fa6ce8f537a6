"""The command line end to end, at reduced size, through the installed entry point."""

import os
import shutil
import subprocess
import sys

import jax
import numpy as np
import pytest
import xarray as xr

import bladejax as bj
from bladejax import cli

#: test_sweep.SMALL: 6 + 2 periods, 64 samples/period, so that the command line's programs are
#: those test_sweep.py compiles (its two-device subprocess, its one-device sweeps).
SMALL = ["--transient-periods", "6", "--window-periods", "2", "--samples-per-period", "64",
         "--no-progress"]


def _bladejax(*args, cwd=None, env=None):
    exe = shutil.which("bladejax")
    cmd = [exe] if exe else [sys.executable, "-m", "bladejax.cli"]
    return subprocess.run(cmd + list(args), capture_output=True, text=True, cwd=cwd, timeout=600,
                          env=env)


#: Two CPU devices, what `import bladejax` gives a process on a 2-core machine (every core);
#: set explicitly so that the test means the same on a machine with more cores.
TWO_DEVICES = {**{k: v for k, v in os.environ.items() if k != "XLA_FLAGS"},
               "XLA_FLAGS": "--xla_force_host_platform_device_count=2"}

_SIMULATE_ON_TWO_DEVICES = """
import sys
import jax
jax.config.update("jax_enable_x64", True)
import numpy as np
import bladejax as bj
assert len(jax.devices()) == 2, jax.devices()
small = dict(transient_periods=6, window_periods=2, samples_per_period=64)
out = {}
for name, crack in (("ref", None), ("40", bj.Crack(blade=0, depth=1.3e-3, location=0.040)),
                    ("65", bj.Crack(blade=0, depth=1.3e-3, location=0.065))):
    one = bj.simulate(bj.Disk(), crack, seed=0, **small)
    for k in bj.Features.__dataclass_fields__:
        out[f"{name}_{k}"] = np.asarray(getattr(one.features, k))
    out[f"{name}_blade"] = np.asarray(one.blade_displacement)
np.savez(sys.argv[1], **out)
"""


def _summary_rows(text):
    """The per-case rows of a sweep summary: (depth mm, loc mm, seed, detected, by amp, by 1x,
    status) as printed, the located blades as array indices: the summary numbers blades 1 … N
    (as the figures do), the results file indexes them 0 … N−1."""
    rows = []
    for line in text.splitlines():
        parts = line.split()
        if len(parts) >= 9 and parts[5] in ("yes", "no"):
            rows.append((float(parts[0]), float(parts[1]), int(parts[2]), parts[5] == "yes",
                         _blade_index(parts[6]), _blade_index(parts[7]),
                         " ".join(parts[8:])))
    return rows


def _blade_index(printed):
    """A printed blade number ("5", "1*"; "-" where a failed case located none) as an index."""
    return -1 if printed == "-" else int(printed.rstrip("*")) - 1


def _check_summary_against_file(stdout, ds):
    """The printed verdicts are the results file's, and those are the criterion applied to the
    file's raw harmonics (2x indicator > 2 × the same seed's uncracked one; argmax |Δ1x|)."""
    rows = _summary_rows(stdout)
    h, ref = ds["harmonics"].values, ds["reference_harmonics"].values
    indicator = np.max(h[..., 1] / h[..., 0], axis=-1)  # (depth, location, seed)
    ref_indicator = np.max(ref[..., 1] / ref[..., 0], axis=-1)  # (seed,)
    by_1x = np.argmax(np.abs(h[..., 0] - ref[None, None, ..., 0]), axis=-1)
    expected = []
    for i, d in enumerate(ds["depth"].values):
        for j, loc in enumerate(ds["location"].values):
            for k, seed in enumerate(ds["seed"].values):
                assert ds["detected"].values[i, j, k] == (indicator[i, j, k]
                                                          > 2 * ref_indicator[k])
                assert ds["located_by_1x"].values[i, j, k] == by_1x[i, j, k]
                expected.append((round(d * 1e3, 2), round(loc * 1e3, 1), int(seed),
                                 bool(ds["detected"].values[i, j, k]),
                                 int(ds["located_by_amplitude"].values[i, j, k]),
                                 int(by_1x[i, j, k]), "ok"))
    assert rows == expected


def test_run_writes_readable_results_and_figures(tmp_path):
    """`bladejax run` as a user runs it (every core: 2 devices here), and its numbers are
    `simulate`'s of the same cases on as many devices, to the last bit, every feature, the
    changes the exact differences of the two solves."""
    out = tmp_path / "out"
    proc = _bladejax("run", "--depths-mm", "1.3", "--locations-mm", "40,65", "--out", str(out),
                     *SMALL, env=TWO_DEVICES)
    assert proc.returncode == 0, proc.stderr
    assert "3 cases solved" in proc.stdout and "0 failed" in proc.stdout
    ds = xr.load_dataset(out / "results.nc")
    # the cracks asked for in mm are in the file in m (a mm/m slip of any factor fails)
    np.testing.assert_allclose(ds["depth"].values, [1.3e-3], rtol=1e-12)
    np.testing.assert_allclose(ds["location"].values, [0.040, 0.065], rtol=1e-12)
    assert ds["depth"].attrs["units"] == "m" and ds["location"].attrs["units"] == "m"
    assert ds["seed"].values.tolist() == [0] and ds.attrs["crack_blade"] == 0
    assert ds["amplitude"].shape == (1, 2, 1, 12)
    assert ds.attrs["options.transient_periods"] == 6 and ds.attrs["options.window_periods"] == 2
    assert np.all(ds["status"].values == 0) and np.all(ds["reference_status"].values == 0)
    np.testing.assert_array_equal(ds["delta_harmonics"].values,
                                  ds["harmonics"].values - ds["reference_harmonics"].values[None, None])
    _check_summary_against_file(proc.stdout, ds)
    assert (out / "summary.txt").read_text().strip() in proc.stdout
    loaded = bj.load(out / "results.nc")
    assert loaded.disk == bj.Disk()
    figures = sorted(p.name for p in (out / "figures").glob("*.png"))
    assert "spectra.png" in figures and "amplitudes.png" in figures
    assert all((out / "figures" / f).stat().st_size > 10_000 for f in figures)
    assert (out / "summary.txt").read_text().startswith("depth mm")
    # simulate, one case at a time, in a process with the same 2 devices
    alone = tmp_path / "alone.npz"
    run = subprocess.run([sys.executable, "-c", _SIMULATE_ON_TWO_DEVICES, str(alone)],
                         env=TWO_DEVICES, capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr
    one = np.load(alone)
    for k in bj.Features.__dataclass_fields__:  # every feature is in the file
        for j, loc in enumerate(("40", "65")):
            np.testing.assert_array_equal(ds[k].values[0, j, 0], one[f"{loc}_{k}"], err_msg=k)
        np.testing.assert_array_equal(ds[f"reference_{k}"].values[0], one[f"ref_{k}"],
                                      err_msg=k)
    for j, loc in enumerate(("40", "65")):
        np.testing.assert_array_equal(ds["delta_amplitude"].values[0, j, 0],
                                      one[f"{loc}_amplitude"] - one["ref_amplitude"])
        np.testing.assert_array_equal(ds["delta_harmonics"].values[0, j, 0],
                                      one[f"{loc}_harmonics"] - one["ref_harmonics"])


# ---- in process, on the shapes test_sweep.py compiles (one device, no new compile) --------

@pytest.fixture
def in_process(monkeypatch):
    """Run `bladejax.cli.main` in this process: jax's backend is started first (one device,
    like the rest of the session: the CLI's XLA_FLAGS come too late to change it) and the
    environment variable the CLI sets is restored afterwards."""
    jax.devices()
    monkeypatch.setenv("XLA_FLAGS", os.environ.get("XLA_FLAGS", ""))
    return cli.main


# Slow: the default run's test_run_writes_readable_results_and_figures checks the same (the
# file's cracks in m, its numbers = simulate's of those cracks, bit for bit, on 2 devices).
@pytest.mark.slow
def test_run_results_are_the_cracks_asked_for(tmp_path, in_process, capsys):
    """`bladejax run` with three locations in mm: the results file holds them in m, and its
    numbers are those of `simulate` of a crack at that many metres (one case at a time)."""
    out = tmp_path / "out"
    code = in_process(["run", "--depths-mm", "1.3", "--locations-mm", "35,65,85", "--seeds", "0",
                       "--chunk-size", "4", "--out", str(out), *SMALL])
    stdout = capsys.readouterr().out
    assert code == 0
    ds = xr.load_dataset(out / "results.nc")
    np.testing.assert_allclose(ds["location"].values, [0.035, 0.065, 0.085], rtol=1e-12)
    np.testing.assert_allclose(ds["depth"].values, [1.3e-3], rtol=1e-12)
    small = dict(transient_periods=6, window_periods=2, samples_per_period=64)
    for j, loc_mm in enumerate((35.0, 65.0, 85.0)):
        one = bj.simulate(bj.Disk(), bj.Crack(blade=0, depth=1.3e-3, location=loc_mm * 1e-3),
                          seed=0, **small)
        np.testing.assert_allclose(ds["harmonics"].values[0, j, 0], one.harmonics, rtol=1e-12)
        np.testing.assert_allclose(ds["amplitude"].values[0, j, 0], one.amplitude, rtol=1e-12)
    intact = bj.simulate(bj.Disk(), None, seed=0, **small)
    np.testing.assert_allclose(ds["reference_harmonics"].values[0], intact.harmonics, rtol=1e-12)
    _check_summary_against_file(stdout, ds)


def test_failed_cases_exit_1_and_are_reported(tmp_path, in_process, capsys):
    """max_steps = 50 in the TOML [solve]: every case fails; the run still writes its results
    (status 1 per case, NaN changes), says so per case and in the last line, and exits 1."""
    config = tmp_path / "fail.toml"
    config.write_text('[sweep]\ndepths = [1e-3]\nlocations = [0.05]\nseeds = [0]\n'
                      '[solve]\ntransient_periods = 6\nwindow_periods = 2\n'
                      'samples_per_period = 64\nmax_steps = 50\n')
    out = tmp_path / "o"
    code = in_process(["sweep", str(config), "--out", str(out), "--no-progress"])
    stdout = capsys.readouterr().out
    assert code == 1
    # "failed" counts the cracked cases without a valid change (here 1: its solve and its
    # reference's both failed)
    assert "2 cases solved" in stdout and "; 1 failed." in stdout
    ds = xr.load_dataset(out / "results.nc")
    assert ds.attrs["options.max_steps"] == 50
    assert ds["status"].values.tolist() == [[[1]]] and ds["reference_status"].values.tolist() == [1]
    assert np.all(np.isnan(ds["delta_harmonics"].values))
    rows = _summary_rows(stdout)
    assert len(rows) == 1 and rows[0][3] is False and rows[0][6] == "solver reached max_steps"


def _sweep_toml(extra="", sweep="depths = [1e-3]\nlocations = [0.05]\n"):
    return f"[sweep]\n{sweep}{extra}"


_MC = "[montecarlo]\ndepths = [1e-3]\nlocations = [0.065]\nn_seeds = 3\n"


@pytest.mark.parametrize("command,text,message", [
    ("sweep", "[sweeps]\ndepths = [1e-3]\n", "unknown tables ['sweeps']"),
    ("sweep", "[sweep]\ndepths = [1e-3]\n", "[sweep] needs depths and locations (m)"),
    ("sweep", _sweep_toml("seed = [1]\n"), "got ['depths', 'locations', 'seed']"),
    ("sweep", _sweep_toml("detection_factor = -1.0\n"), "detection_factor = -1.0"),
    ("sweep", _sweep_toml(sweep="depths = [3e-3]\nlocations = [0.05]\n"),
     "Crack.depth = 0.003 m is out of range: allowed [0, 0.0025)"),
    ("sweep", _sweep_toml(sweep="depths = [1e-3]\nlocations = [65.0]\n"),
     "Crack.location = 65.0 m is out of range: allowed [0, 0.095] m"),
    ("sweep", _sweep_toml("[solve]\nrtoll = 1e-3\n"), "[solve] has unknown keys ['rtoll']"),
    ("sweep", _sweep_toml("[solve]\nsolver = \"Bogus\"\n"), "solver = 'Bogus' is not allowed"),
    ("sweep", _sweep_toml("[solve]\nwindow_periods = 0\n"),
     "window_periods = 0 is out of range: allowed integers in [1, inf)"),
    ("sweep", "[disk.shroud_law]\ntype = \"Coulomb\"\n" + _sweep_toml(),
     "[disk.shroud_law] type = 'Coulomb': allowed"),
    ("sweep", "[disk]\ngap_left = -1e-6\n" + _sweep_toml(), "Disk.gap_left = -1e-06 m"),
    ("sweep", "[sweep\ndepths = [1e-3]\n", "bladejax sweep: error:"),  # not TOML
    ("montecarlo", "[sensor]\n" + _MC, "unknown tables ['sensor']"),
    ("montecarlo", "[montecarlo]\ndepths = [1e-3]\nlocations = [0.065]\n",
     "[montecarlo] needs depths and locations (m) and n_seeds"),
    ("montecarlo", _MC.replace("n_seeds = 3", "n_seeds = 1"),
     "n_seeds = 1 is out of range: allowed integers in [2, inf)"),
    ("montecarlo", _MC + "pod_link = \"weibull\"\n", "pod_link = 'weibull'"),
    ("montecarlo", _MC + "false_alarm_target = 1.5\n", "false_alarm_target = 1.5 is out of range: allowed (0, 1)"),
    ("montecarlo", _MC + "[[sensors]]\ntype = \"laser\"\n", "sensor type = 'laser'"),
    ("montecarlo", _MC + "[[sensors]]\ntype = \"white_noise\"\nstd = -1e-6\n",
     "WhiteNoise.std = -1e-06 m is out of range: allowed [0, inf) m"),
    ("montecarlo", _MC + "[[sensors]]\ntype = \"tip_timing\"\nprobes = 4\n",
     "4 distinct phases"),
    ("montecarlo", _MC + "[solve]\nsamples_per_period = 8\n",
     "samples_per_period = 8 is out of range: allowed integers in [16, inf)"),
])
def test_config_errors_exit_2_naming_the_value(tmp_path, in_process, capsys, command, text,
                                               message):
    config = tmp_path / "bad.toml"
    config.write_text(text)
    assert in_process([command, str(config), "--no-progress", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"bladejax {command}: error:") and message in err, err
    assert not (tmp_path / "o" / "results.nc").exists()


def test_missing_config_file_exits_2_naming_it(tmp_path, in_process, capsys):
    missing = tmp_path / "nowhere.toml"
    assert in_process(["sweep", str(missing)]) == 2
    assert str(missing) in capsys.readouterr().err


def test_sweep_config(tmp_path, in_process):
    """`bladejax sweep CONFIG.toml` (in this process: `cli.main`, what the entry point calls;
    the entry point itself runs in test_run_writes_readable_results_and_figures and
    test_bad_config_names_the_field): the TOML's disk, law (a non-default value of its own
    table), grid and sizes reach the results file and its checkpoint. test_sweep.py's sizes and
    2 cases on one device: its compiled program, no new compile (a law's values are inputs)."""
    config = tmp_path / "tiny.toml"
    config.write_text(
        '[disk]\nmistuning_std = 0.02\n[disk.tenon_law]\ntype = "MacroslipFriction"\n'
        'slip_velocity = 3.0e-5\n'
        '[sweep]\ndepths = [1.0e-3]\nlocations = [0.05]\nseeds = [2]\n'
        f'checkpoint_dir = "{(tmp_path / "ckpt").as_posix()}"\n'
        '[solve]\ntransient_periods = 6\nwindow_periods = 2\nsamples_per_period = 64\n')
    assert in_process(["sweep", str(config), "--out", str(tmp_path / "o"), "--no-progress"]) == 0
    result = bj.load(tmp_path / "o" / "results.nc")
    assert result.disk.mistuning_std == 0.02
    assert result.disk.tenon_law == bj.MacroslipFriction(slip_velocity=3.0e-5)
    assert list(result.seeds) == [2]
    np.testing.assert_allclose(result.depths, [1.0e-3], rtol=1e-12)  # [sweep] is in m
    np.testing.assert_allclose(result.locations, [0.05], rtol=1e-12)
    assert (result.options.transient_periods, result.options.window_periods,
            result.options.samples_per_period) == (6, 2, 64)
    assert result.ok.all() and np.all(np.isfinite(result.delta_harmonics))
    assert any((tmp_path / "ckpt").glob("cases_*.npz"))


@pytest.mark.parametrize("args,message", [
    (["run", "--depths-mm", "3.0"], "Crack.depth = 0.003 m is out of range: allowed [0, 0.0025)"),
    (["run", "--locations-mm", "120"], "Crack.location = 0.12 m is out of range"),
    (["run", "--crack-blade", "12"], "Crack.blade = 12 is out of range"),
    (["run", "--solver", "Bogus"], "solver = 'Bogus' is not allowed"),
])
def test_bad_input_exits_2_naming_the_value(args, message, in_process, capsys, tmp_path):
    # In this process (`cli.main`, what the entry point calls; a fresh interpreter each cost
    # 5-10 s of the default run): the entry point's own exit code 2 is checked by
    # test_bad_config_names_the_field.
    assert in_process([*args, *SMALL, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"bladejax {args[0]}: error:") and message in err, err
    assert not (tmp_path / "o" / "results.nc").exists()


def test_bad_config_names_the_field(tmp_path, in_process, capsys):
    config = tmp_path / "bad.toml"
    config.write_text('[disk]\nlenght = 0.1\n[sweep]\ndepths=[1e-3]\nlocations=[0.05]\n')
    proc = _bladejax("sweep", str(config), "--no-progress")  # through the installed entry point
    assert proc.returncode == 2 and "[disk] has no field 'lenght'" in proc.stderr
    config.write_text('[disk]\nrpm = -5.0\n[sweep]\ndepths=[1e-3]\nlocations=[0.05]\n')
    assert in_process(["sweep", str(config), "--no-progress"]) == 2
    assert "Disk.rpm = -5.0 rev/min is out of range" in capsys.readouterr().err


def test_help_documents_the_commands(in_process, capsys):
    proc = _bladejax("--help")  # through the installed entry point
    assert proc.returncode == 0 and "run" in proc.stdout and "sweep" in proc.stdout
    with pytest.raises(SystemExit) as done:  # argparse's own exit, in this process
        in_process(["run", "--help"])
    out = capsys.readouterr().out
    assert done.value.code == 0 and "--depths-mm" in out and "--out" in out
