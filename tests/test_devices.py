"""Every core by default, LocalDevices(n), and the per-user compilation cache (_devices.py)."""

import json
import os
import subprocess
import sys

import jax
import numpy as np
import pytest

import bladejax as bj
from bladejax._engine import _devices

# The sweep of test_sweep.py (same sizes and chunk): the suite compiles its programs once.
SMALL = dict(transient_periods=6, window_periods=2, samples_per_period=64)
SWEEP = dict(depths=[0.8e-3, 1.3e-3], locations=[0.065], seeds=[0, 3], **SMALL)
FIELDS = ("amplitude", "harmonics", "spectrum", "tenon_harmonics", "num_steps", "status")
CORES = _devices.local_cores()

# A fresh interpreter: the device count is fixed when jax's backend starts.
SCRIPT = """
import json, sys, jax, numpy as np
jax.config.update("jax_enable_x64", True)
import bladejax as bj
out = {{"n_local": len(jax.local_devices())}}
for name, devices in {runs!r}:
    run = bj.Run(chunk_size=4, progress=False, executor=bj.LocalDevices(devices))
    r = bj.sweep(bj.Disk(), run=run, **{sweep!r})
    f = bj.Features(**{{k: np.concatenate([np.asarray(getattr(r.reference, k)),
                                          np.asarray(getattr(r.cracked, k)).reshape(
                                              (-1,) + getattr(r.cracked, k).shape[3:])])
                       for k in bj.Features.__dataclass_fields__}})
    np.savez(sys.argv[1] + name + ".npz", **{{k: np.asarray(getattr(f, k)) for k in {fields!r}}})
print(json.dumps(out))
"""


def _flat(r):
    """A SweepResult's features, references first (the order of run_cases)."""
    return {k: np.concatenate([np.asarray(getattr(r.reference, k)),
                               np.asarray(getattr(r.cracked, k)).reshape(
                                   (-1,) + getattr(r.cracked, k).shape[3:])]) for k in FIELDS}


def _fresh(tmp_path, runs, **env):
    script = SCRIPT.format(runs=runs, sweep=SWEEP, fields=FIELDS)
    environ = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    environ.update(env)
    proc = subprocess.run([sys.executable, "-c", script, str(tmp_path) + "/"], env=environ,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _same(a, b):
    for k in FIELDS:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


def test_import_gives_one_device_per_core_unless_the_user_chose():
    script = "import jax, bladejax; print(len(jax.local_devices()))"
    environ = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    for env, expected in (({}, CORES),
                          ({"XLA_FLAGS": "--xla_force_host_platform_device_count=3"}, 3),
                          ({"BLADEJAX_NO_HOST_DEVICES": "1"}, 1)):  # the documented opt-out
        proc = subprocess.run([sys.executable, "-c", script], env={**environ, **env},
                              capture_output=True, text=True, timeout=300)
        assert proc.returncode == 0, proc.stderr
        assert int(proc.stdout.split()[-1]) == expected


@pytest.mark.slow  # two fresh interpreters that compile (~80 s on a shared 2-core VM)
@pytest.mark.skipif(CORES < 2, reason="needs 2 cores")
def test_import_uses_every_core_and_counts_give_todays_bits(tmp_path):
    # No XLA_FLAGS: `import bladejax` gives jax one CPU device per core.
    fresh = _fresh(tmp_path, [("default", None), ("one", 1)])
    assert fresh["n_local"] == CORES
    # Today's way to the same count, by hand: bit for bit the same numbers.
    flagged = _fresh(tmp_path, [("flag", None)],
                     XLA_FLAGS=f"--xla_force_host_platform_device_count={CORES}")
    assert flagged["n_local"] == CORES
    with np.load(tmp_path / "default.npz") as a, np.load(tmp_path / "flag.npz") as b:
        _same(a, b)
    # LocalDevices(1) there is this one-device process (the suite's) to the last bit ...
    here = _flat(bj.sweep(bj.Disk(), run=bj.Run(chunk_size=4, progress=False), **SWEEP))
    assert len(jax.local_devices()) == 1
    with np.load(tmp_path / "one.npz") as one, np.load(tmp_path / "default.npz") as every:
        _same(one, here)
        # ... and the count matters (XLA compiles the split program differently), so the
        # comparisons above can tell counts apart.
        assert not np.array_equal(one["harmonics"], every["harmonics"])


def test_started_backend_warns_once_with_the_way_out():
    script = ("import warnings, jax\n"
              "jax.numpy.zeros(1)  # the backend starts before bladejax is imported\n"
              "import bladejax as bj\n"
              "with warnings.catch_warnings(record=True) as w:\n"
              "    warnings.simplefilter('always')\n"
              "    bj._engine._devices.resolve_devices(None); bj._engine._devices.resolve_devices(None)\n"
              "print(len(w)); print(w[0].message if w else '')\n")
    environ = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    proc = subprocess.run([sys.executable, "-c", script], env=environ, capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    count, message = proc.stdout.split("\n", 1)
    if CORES < 2:
        assert count == "0"  # one core: nothing left unused, no warning
        pytest.skip("1 core: the warning about unused cores needs 2 or more")
    assert count == "1"
    assert f"1 CPU device(s) of the {CORES} cores" in message
    assert f"--xla_force_host_platform_device_count={CORES}" in message


def test_devices_argument_is_checked():
    n = len(jax.local_devices())
    for bad, match in ((0, "devices = 0 is out of range: allowed 1 to"),
                       (n + 1, f"devices = {n + 1} is out of range: allowed 1 to {n}"),
                       (True, "devices = True is not allowed"),
                       ("cpu", "devices = 'cpu' is not allowed"),
                       ([], "devices = \\[\\] is not allowed")):
        with pytest.raises(ValueError, match=match):
            _devices.resolve_devices(bad)
    assert _devices.resolve_devices(1) == tuple(jax.local_devices()[:1])
    assert _devices.resolve_devices(jax.local_devices()) == tuple(jax.local_devices())
    with pytest.raises(ValueError, match="LocalDevices.devices = 0 is out of range"):
        bj.LocalDevices(0)
    with pytest.raises(ValueError, match=f"LocalDevices.devices = {n + 1} is out of range: "
                                         f"allowed 1 to {n}"):
        bj.sweep(bj.Disk(), depths=[1e-3], locations=[0.05], **SMALL,
                 run=bj.Run(progress=False, executor=bj.LocalDevices(n + 1)))


@pytest.fixture
def restore_cache():
    before = jax.config.jax_compilation_cache_dir
    yield
    bj.compilation_cache(before is not None, before)


def test_compilation_cache_default_opt_out_and_users_own(tmp_path, monkeypatch, restore_cache):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    jax.config.update("jax_compilation_cache_dir", None)
    _devices._default_compilation_cache()  # what `import bladejax` runs
    assert jax.config.jax_compilation_cache_dir == str(tmp_path / "xdg" / "bladejax" / "jax")
    assert (tmp_path / "xdg" / "bladejax" / "jax").is_dir()
    # the user's own folder is kept
    jax.config.update("jax_compilation_cache_dir", str(tmp_path / "mine"))
    _devices._default_compilation_cache()
    assert jax.config.jax_compilation_cache_dir == str(tmp_path / "mine")
    # opt out by environment variable ...
    jax.config.update("jax_compilation_cache_dir", None)
    monkeypatch.setenv("BLADEJAX_NO_COMPILE_CACHE", "1")
    _devices._default_compilation_cache()
    assert jax.config.jax_compilation_cache_dir is None
    # ... or by argument
    assert bj.compilation_cache(True, tmp_path / "c") == tmp_path / "c"
    assert bj.compilation_cache(False) is None
    assert jax.config.jax_compilation_cache_dir is None
