"""The command line end to end, at reduced size, through the installed entry point."""

import shutil
import subprocess
import sys

import numpy as np
import pytest
import xarray as xr

import bladejax as bj

SMALL = ["--transient-periods", "5", "--window-periods", "2", "--samples-per-period", "32",
         "--no-progress"]


def _bladejax(*args, cwd=None):
    exe = shutil.which("bladejax")
    cmd = [exe] if exe else [sys.executable, "-m", "bladejax.cli"]
    return subprocess.run(cmd + list(args), capture_output=True, text=True, cwd=cwd, timeout=600)


def test_run_writes_readable_results_and_figures(tmp_path):
    out = tmp_path / "out"
    proc = _bladejax("run", "--depths-mm", "1.3", "--locations-mm", "40,65", "--out", str(out),
                     *SMALL)
    assert proc.returncode == 0, proc.stderr
    assert "detected" in proc.stdout and "3 cases solved" in proc.stdout
    ds = xr.load_dataset(out / "results.nc")
    assert ds["amplitude"].shape == (1, 2, 1, 12)
    assert np.all(np.isfinite(ds["delta_harmonics"].values))
    assert ds["depth"].attrs["units"] == "m"
    loaded = bj.load(out / "results.nc")
    assert loaded.disk == bj.Disk()
    figures = sorted(p.name for p in (out / "figures").glob("*.png"))
    assert "spectra.png" in figures and "amplitudes.png" in figures
    assert all((out / "figures" / f).stat().st_size > 10_000 for f in figures)
    assert (out / "summary.txt").read_text().startswith("depth mm")


def test_sweep_config(tmp_path):
    config = tmp_path / "tiny.toml"
    config.write_text(
        '[disk]\nmistuning_std = 0.02\n[disk.shroud_law]\ntype = "MemorylessFriction"\n'
        '[sweep]\ndepths = [1.0e-3]\nlocations = [0.05]\nseeds = [2]\n'
        f'checkpoint_dir = "{(tmp_path / "ckpt").as_posix()}"\n'
        '[solve]\ntransient_periods = 5\nwindow_periods = 2\nsamples_per_period = 32\n')
    proc = _bladejax("sweep", str(config), "--out", str(tmp_path / "o"), "--no-progress")
    assert proc.returncode == 0, proc.stderr
    result = bj.load(tmp_path / "o" / "results.nc")
    assert result.disk.mistuning_std == 0.02
    assert isinstance(result.disk.shroud_law, bj.MemorylessFriction)
    assert list(result.seeds) == [2]
    assert any((tmp_path / "ckpt").glob("cases_*.npz"))


@pytest.mark.parametrize("args,message", [
    (["run", "--depths-mm", "3.0"], "Crack.depth = 0.003 m is out of range: allowed [0, 0.0025)"),
    (["run", "--locations-mm", "120"], "Crack.location = 0.12 m is out of range"),
    (["run", "--crack-blade", "12"], "Crack.blade = 12 is out of range"),
    (["run", "--solver", "Bogus"], "solver = 'Bogus' is not allowed"),
])
def test_bad_input_exits_2_naming_the_value(args, message):
    proc = _bladejax(*args, *SMALL)
    assert proc.returncode == 2
    assert message in proc.stderr


def test_bad_config_names_the_field(tmp_path):
    config = tmp_path / "bad.toml"
    config.write_text('[disk]\nlenght = 0.1\n[sweep]\ndepths=[1e-3]\nlocations=[0.05]\n')
    proc = _bladejax("sweep", str(config), "--no-progress")
    assert proc.returncode == 2 and "[disk] has no field 'lenght'" in proc.stderr
    config.write_text('[disk]\nrpm = -5.0\n[sweep]\ndepths=[1e-3]\nlocations=[0.05]\n')
    proc = _bladejax("sweep", str(config), "--no-progress")
    assert proc.returncode == 2 and "Disk.rpm = -5.0 rev/min is out of range" in proc.stderr


def test_help_documents_the_commands():
    proc = _bladejax("--help")
    assert proc.returncode == 0 and "run" in proc.stdout and "sweep" in proc.stdout
    proc = _bladejax("run", "--help")
    assert "--depths-mm" in proc.stdout and "--out" in proc.stdout
