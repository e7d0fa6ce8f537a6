"""Chunk programs kept once per machine (_exported.py): loaded instead of traced, the traced
program's bits, and a fallback with one warning for every way a kept program can fail."""

import json
import os
import subprocess
import sys
import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import bladejax as bj
from bladejax._engine import _batch, _exported
from helpers import count_calls

# The sweep sizes of test_sweep.py / test_devices.py: the suite compiles these programs once.
SMALL = dict(transient_periods=6, window_periods=2, samples_per_period=64)
CASES = dict(depths=[0.8e-3, 1.3e-3, 0.0, 1.0e-3], locations=[0.065] * 4, seeds=[0, 3, 3, 0],
             blades=[0, 0, 0, 0])
FIELDS = tuple(bj.Features.__dataclass_fields__)
ONE_DEVICE = bj.Run(chunk_size=4, progress=False, executor=bj.LocalDevices(1))


@pytest.fixture
def kept(tmp_path, monkeypatch):
    """A fresh per-user cache folder, the program cache on, nothing kept in this process."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    monkeypatch.delenv("BLADEJAX_NO_COMPILE_CACHE", raising=False)
    monkeypatch.setattr(_exported, "_programs", {})
    monkeypatch.setattr(_exported, "_state", {"warned": False})
    assert _exported.enabled()  # conftest turns jax's persistent cache on
    return tmp_path / "xdg" / "bladejax" / "exported"


def _counted(calls):
    def fn(x, y):
        calls["n"] += 1  # runs only when jax traces fn
        return jnp.sin(x) * y, jnp.cumsum(x)

    return fn


ARGS = (jnp.linspace(0.0, 1.0, 7), jnp.asarray(3.0))
DEVICE = tuple(jax.local_devices()[:1])


def _call(fn):
    return _exported.call("toy", fn, "toy", ARGS, DEVICE)


def test_a_kept_program_is_loaded_not_traced(kept):
    calls = {"n": 0}
    fn = _counted(calls)
    first = _call(fn)
    assert calls["n"] == 1 and len(list(kept.glob("toy-*.bin"))) == 1
    _exported._programs.clear()  # as in a new process
    second = _call(fn)
    assert calls["n"] == 1  # read from the file, not traced
    expected = jax.jit(fn)(*ARGS)
    for a, b, c in zip(first, second, expected):
        np.testing.assert_array_equal(a, c)
        np.testing.assert_array_equal(b, c)
    # another shape is another program
    _exported.call("toy", fn, "toy", (jnp.zeros(3), jnp.asarray(1.0)), DEVICE)
    assert calls["n"] == 3 and len(list(kept.glob("toy-*.bin"))) == 2


@pytest.mark.parametrize("damage", ["garbage", "truncated", "flipped"])
def test_a_damaged_file_is_replaced_with_one_warning(kept, damage):
    calls = {"n": 0}
    fn = _counted(calls)
    _call(fn)
    (path,) = kept.glob("toy-*.bin")
    data = path.read_bytes()
    path.write_bytes({"garbage": b"not a program",
                      "truncated": data[: len(data) // 2],
                      "flipped": data[:-10] + bytes(b ^ 0xFF for b in data[-10:])}[damage])
    _exported._programs.clear()
    with pytest.warns(RuntimeWarning, match="could not be read") as record:
        out = _call(fn)
    assert len([w for w in record if "bladejax" in str(w.message)]) == 1
    for a, c in zip(out, jax.jit(fn)(*ARGS)):
        np.testing.assert_array_equal(a, c)
    assert path.read_bytes() == data  # exported again, whole
    _exported._programs.clear()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        _call(fn)
    assert calls["n"] == 2  # the first export and the one after the damage


def test_no_export_falls_back_to_tracing_with_one_warning(kept, monkeypatch):
    def no_flatbuffers(*args):
        raise ModuleNotFoundError("No module named 'flatbuffers'")

    monkeypatch.setattr(_exported, "_export", no_flatbuffers)
    calls = {"n": 0}
    fn = _counted(calls)
    with pytest.warns(RuntimeWarning, match="flatbuffers") as record:
        out = _call(fn)
        _exported.call("toy", fn, "other", ARGS, DEVICE)  # a second program: no second warning
    assert len(record) == 1
    for a, c in zip(out, jax.jit(fn)(*ARGS)):
        np.testing.assert_array_equal(a, c)
    assert not kept.exists()


def test_an_error_of_the_program_itself_is_raised_without_a_warning(kept):
    def bad(x, y):
        raise ValueError("samples_per_period = 8 is not allowed")

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ValueError, match="samples_per_period = 8"):
            _call(bad)


def test_the_compile_cache_opt_out_turns_it_off(kept, monkeypatch):
    monkeypatch.setenv("BLADEJAX_NO_COMPILE_CACHE", "1")
    assert not _exported.enabled()
    calls = {"n": 0}
    _call(_counted(calls))
    assert calls["n"] == 1 and not kept.exists()
    monkeypatch.delenv("BLADEJAX_NO_COMPILE_CACHE")
    before = jax.config.jax_compilation_cache_dir
    try:
        bj.compilation_cache(False)
        assert not _exported.enabled()
    finally:
        bj.compilation_cache(before is not None, before)
    assert _exported.enabled()


def test_the_key_changes_with_what_changes_the_program():
    key = _exported.program_key("chunk", "s", ARGS, 1)
    assert key == _exported.program_key("chunk", "s", ARGS, 1)
    assert key != _exported.program_key("chunk", "t", ARGS, 1)
    assert key != _exported.program_key("chunk", "s", ARGS, 2)
    assert key != _exported.program_key("chunk", "s", (ARGS[0][:3], ARGS[1]), 1)
    assert key != _exported.program_key("chunk", "s", (ARGS[0].astype(jnp.float32), ARGS[1]),
                                        1)
    text = _exported.static_text(bj.Disk(), bj.SolveOptions())
    assert text == _exported.static_text(bj.Disk(), bj.SolveOptions())
    assert text != _exported.static_text(bj.Disk(n_blades=10), bj.SolveOptions())
    assert text != _exported.static_text(bj.Disk(), bj.SolveOptions(window_periods=4))
    assert text != _exported.static_text(
        bj.Disk(shroud_law=bj.JenkinsElement(exponent=50.0)), bj.SolveOptions())


def test_tolerances_and_law_values_are_inputs_of_one_kept_program(kept):
    """Solves at another rtol, transient tolerance, slip velocity, gap smoothing or speed (the
    period sets the sample times), and from given starts (a warm start: every chunk carries a
    start per case, rest included), run the one kept chunk program (its inputs, not its text),
    and each value takes effect: the steps and the features change with it."""
    base = _features()
    variants = {
        "rtol": _features(options=bj.SolveOptions(**SMALL, rtol=1e-5, atol=1e-8)),
        "transient_rtol": _features(options=bj.SolveOptions(
            **SMALL, solver=bj.IMEX(transient_rtol=1e-4))),
        "slip_velocity": _batch.run_cases(
            bj.Disk(tenon_law=bj.MacroslipFriction(slip_velocity=1e-4)), **CASES,
            run=ONE_DEVICE, options=bj.SolveOptions(**SMALL)),
        "smoothing": _batch.run_cases(
            bj.Disk(gap_law=bj.UnilateralSpring(smoothing=1e-6)), **CASES, run=ONE_DEVICE,
            options=bj.SolveOptions(**SMALL)),
        "rpm": _batch.run_cases(bj.Disk(rpm=5500.0), **CASES, run=ONE_DEVICE,
                                options=bj.SolveOptions(**SMALL)),
        # every trunk displaced by 10 um at t = 0 (the uncracked orbit's 1x is ~1.4 mm)
        "y0": _features(y0=np.zeros((4, 5, 12)) + 1e-5 * (np.arange(5) == 1)[None, :, None])}
    assert len(list(kept.glob("chunk-*.bin"))) == 1
    for name, f in variants.items():
        assert np.all(np.asarray(f.status) == 0), name
        assert not np.array_equal(f.num_steps, base.num_steps), name
        assert not np.array_equal(f.harmonics, base.harmonics), name


def _features(options=None, **kw):
    return _batch.run_cases(bj.Disk(), **CASES, run=ONE_DEVICE,
                            options=options or bj.SolveOptions(**SMALL), **kw)


def test_the_kept_chunk_program_gives_the_traced_bits(kept, monkeypatch):
    loaded = _features()  # exported, then run from the bytes written
    assert len(list(kept.glob("chunk-*.bin"))) == 1
    _exported._programs.clear()
    traces = count_calls(monkeypatch, _batch, "solve_window")
    again = _features()  # as in a new process: loaded, not traced
    assert traces["n"] == 0
    monkeypatch.setenv("BLADEJAX_NO_COMPILE_CACHE", "1")
    traced = _features()
    assert traces["n"] == 1
    for k in FIELDS:
        np.testing.assert_array_equal(getattr(loaded, k), getattr(traced, k), err_msg=k)
        np.testing.assert_array_equal(getattr(again, k), getattr(traced, k), err_msg=k)


# Two devices need a fresh interpreter (the count is fixed when jax's backend starts).
SCRIPT = """
import json, sys, jax, numpy as np
jax.config.update("jax_enable_x64", True)
import bladejax as bj
from bladejax._engine import _batch
traces = {{"n": 0}}
real = _batch.solve_window
def counting(*args):
    traces["n"] += 1
    return real(*args)
_batch.solve_window = counting
panel = bj.SensorPanel(sensors=(bj.ExactSensor(), bj.WhiteNoise(std=1e-7)))
out = {{}}
for name, m in (("exact", None), ("panel", panel)):
    run = bj.Run(chunk_size=4, progress=False, executor=bj.LocalDevices(2))
    f = _batch.run_cases(bj.Disk(), **{cases!r}, run=run,
                         measurement=m, measurement_seed=5, options=bj.SolveOptions(**{small!r}))
    out.update({{name + "_" + k: np.asarray(getattr(f, k)) for k in bj.Features.__dataclass_fields__}})
np.savez(sys.argv[1], **out)
print(json.dumps({{"traces": traces["n"], "devices": len(jax.local_devices())}}))
"""


def _process(tmp_path, name, **env):
    # A user's environment: without the suite's EQX_ON_ERROR=nan (conftest.py), under which
    # the white-noise sensor's check would be no host callback and its reading exportable.
    environ = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", "EQX_ON_ERROR")}
    environ.update(XDG_CACHE_HOME=str(tmp_path / "xdg"),
                   XLA_FLAGS="--xla_force_host_platform_device_count=2", **env)
    script = SCRIPT.format(cases=CASES, small=SMALL)
    proc = subprocess.run([sys.executable, "-c", script, str(tmp_path / f"{name}.npz")],
                          env=environ, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr
    assert "could not" not in proc.stderr, proc.stderr  # no fallback warning
    return json.loads(proc.stdout.strip().splitlines()[-1]), np.load(tmp_path / f"{name}.npz")


@pytest.mark.slow  # three fresh interpreters that compile 2-device programs (~2 min here)
def test_two_devices_second_process_loads_and_gives_the_traced_bits(tmp_path):
    first, exported = _process(tmp_path, "first")
    assert first["devices"] == 2 and first["traces"] > 0
    # Kept: the split solve and the reading of each of the two measurements (the test asked
    # for 3 when the panel's reading could not be serialised; it failed at 3713a75 too).
    assert len(list((tmp_path / "xdg" / "bladejax" / "exported").glob("chunk-*.bin"))) == 4
    second, loaded = _process(tmp_path, "second")
    assert second["traces"] == 0  # nothing traced: every program read from its file
    third, traced = _process(tmp_path, "traced", BLADEJAX_NO_COMPILE_CACHE="1")
    assert third["traces"] > 0
    for k in traced.files:
        np.testing.assert_array_equal(exported[k], traced[k], err_msg=k)
        np.testing.assert_array_equal(loaded[k], traced[k], err_msg=k)
