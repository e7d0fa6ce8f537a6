"""Bad input of every kind, on every field and every TOML key (issue 14 point 1), by property-based
tests: each generated value is invalid by construction (a wrong type, a non-finite number, or a
value out of range) and must be refused with a TypeError or ValueError whose message names the
field and says what is allowed. Nothing is ever solved: the solve itself is replaced by a trap,
so an invalid value that slipped through the checks fails the test as "accepted".

The number of invalid inputs tried is counted per group and printed at the end of the session
(tests/conftest.py) and checked here against a floor.
"""

import argparse
import dataclasses
import datetime
import json
import math

import tomllib

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

import jax

import bladejax as bj
from bladejax import cli
from bladejax._engine import _batch, _solve
from bladejax._model import _disk
from bladejax._solvers import _harmonic

EXAMPLES = 6  # per field: the fields are many, and each example only builds objects
SETTINGS = settings(max_examples=EXAMPLES, deadline=None, database=None, derandomize=True,
                    suppress_health_check=[HealthCheck.too_slow])


# equinox warns when a numpy bool or array is stored in a static field, just before
# __check_init__ refuses it: expected here, where such values are tried on purpose.
pytestmark = pytest.mark.filterwarnings("ignore:A JAX array is being set as static")


class SolveReached(AssertionError):
    """An invalid value got past every check to the solve."""


@pytest.fixture(scope="module", autouse=True)
def no_solves():
    with pytest.MonkeyPatch.context() as mp:
        def trap(*args, **kwargs):
            raise SolveReached("an invalid input reached the solve")

        mp.setattr(_batch, "_chunk_features", trap)
        mp.setattr(_batch, "_chunk_outputs", trap)  # simulate's solve (_batch.solve_case)
        mp.setattr(_harmonic, "_sensitivities", trap)  # periodic_sensitivities
        mp.setattr(_harmonic, "_continued", trap)  # solve_periodic's Newton
        yield


def _refused(call, *names, counter, group):
    """`call()` raises exactly TypeError or ValueError, naming one of `names` and what is
    allowed; counts the input."""
    counter[group] += 1
    try:
        call()
    except (TypeError, ValueError) as err:
        assert type(err) in (TypeError, ValueError), f"{type(err).__name__}: {err}"
        message = str(err)
        assert any(n in message for n in names), (names, message)
        assert any(w in message for w in ("allowed", "needs at least")), message
        return
    pytest.fail(f"accepted: {names}")


# --- invalid values, by what the field is -----------------------------------------------------

_WORDS = st.text(alphabet="abcxyz019.-e", max_size=6)
NOT_A_NUMBER = st.one_of(
    st.booleans(), st.just(np.bool_(True)), _WORDS, st.none(), st.complex_numbers(max_magnitude=10),
    st.just(np.complex128(1 + 2j)), st.lists(st.floats(0.1, 1.0), max_size=3),
    st.tuples(st.floats(0.1, 1.0)), st.dictionaries(_WORDS, st.integers(), max_size=2),
    st.binary(max_size=3), st.just(np.array(["0.1"])), st.just(object()),
    st.just(datetime.date(2019, 5, 27)))
NOT_FINITE = st.sampled_from([math.nan, math.inf, -math.inf, np.float64(math.nan)])


def bad_real(low=0.0, low_open=False, high=None, high_open=False):
    """Invalid values for a real field whose interval is [low, high] (or open ends; None: no
    bound)."""
    options = [NOT_A_NUMBER, NOT_FINITE]
    if low is not None:
        below = st.floats(max_value=low, exclude_max=not low_open, allow_nan=False,
                          allow_infinity=False)
        options += [below, below.map(np.float64)]
    if high is not None:
        options.append(st.floats(min_value=high, exclude_min=not high_open, allow_nan=False,
                                 allow_infinity=False))
    return st.one_of(*options)


def bad_int(low=0, high=None):
    """Invalid values for an integer field in [low, high]: no floats (2.0 or 2.5), no bools."""
    options = [NOT_A_NUMBER, NOT_FINITE, st.floats(-10, 10), st.just(2.0),
               st.integers(max_value=low - 1),
               st.integers(min_value=-2**62, max_value=low - 1).map(np.int64)]
    if high is not None:
        options.append(st.integers(min_value=high + 1))
    return st.one_of(*options)


# Seeds: [0, 2**63) (they reach jax.random.PRNGKey as int64): below, and beyond int64.
BAD_SEED = st.one_of(bad_int(0), st.integers(min_value=2**63, max_value=2**80),
                     st.just(np.uint64(2**63)))
# Sizes that cannot fit in any memory (refused before anything is allocated).
HUGE = st.integers(min_value=2**44, max_value=2**70)

BAD_BOOL = st.one_of(st.integers(0, 1), st.floats(0, 1), _WORDS, st.none(), st.just([True]))
BAD_STR = st.one_of(st.integers(), st.floats(), st.booleans(), st.none(), st.just(["rotating"]),
                    st.just("rotate"), st.just("Rotating"))


def bad_law(wrong_kind):
    """Invalid values for a law field: not a law, or a law of another kind."""
    return st.one_of(st.integers(), _WORDS, st.none(), st.just({}), st.just([]),
                     st.just(wrong_kind))


def bad_batch(low=0.0, low_open=False, high=None, high_open=False, integers=False):
    """Invalid batches: not a 1-D sequence, empty, or with one invalid entry."""
    entry = bad_int(0, None if high is None else int(high) - 1) if integers else bad_real(
        low, low_open, high, high_open)
    good = st.just(1) if integers else st.just(
        0.5 if low is None else 0.5 * (low + (high if high else 1e-3)))
    return st.one_of(
        st.floats(1e-4, 1e-3), st.integers(0, 3), _WORDS, st.none(), st.just([]),
        st.just(np.zeros((2, 2))), st.just(np.array([1 + 1j])), st.just(np.array([True])),
        st.just([[1e-3]]), st.lists(entry, min_size=1, max_size=3),
        st.tuples(good, entry), entry.map(lambda e: [e]))


# --- Disk, Crack, the laws ------------------------------------------------------------------

_POSITIVE = {name for name, _, zero_ok in _disk._DISK_FIELDS if not zero_ok}
DISK_FIELDS = {name: bad_real(0.0, low_open=name in _POSITIVE) for name, _, _ in
               _disk._DISK_FIELDS}
DISK_FIELDS.update({
    "poisson_ratio": bad_real(0.0, high=0.5, high_open=True), "n_blades": bad_int(2, 10_000),
    "engine_order": bad_int(1), "spin_softening": BAD_BOOL, "crack_base": BAD_STR,
    "tenon_law": bad_law(bj.UnilateralSpring()), "gap_law": bad_law(bj.MacroslipFriction()),
    "shroud_law": bad_law(bj.CosineBreathing()), "breathing_law": bad_law(bj.JenkinsElement())})


def test_every_disk_field_is_covered():
    assert set(DISK_FIELDS) == {f.name for f in dataclasses.fields(bj.Disk)}


@pytest.mark.parametrize("field", sorted(DISK_FIELDS))
@SETTINGS
@given(data=st.data())
def test_disk_refuses_invalid_values(field, data, invalid_inputs):
    value = data.draw(DISK_FIELDS[field])
    _refused(lambda: bj.Disk(**{field: value}), f"Disk.{field}", counter=invalid_inputs,
             group="Disk")


LAWS = {
    (bj.MacroslipFriction, "slip_velocity"): bad_real(0.0, low_open=True),
    (bj.UnilateralSpring, "smoothing"): bad_real(0.0, low_open=True),
    (bj.JenkinsElement, "exponent"): bad_real(1.0),
    (bj.MemorylessFriction, "sharpness"): bad_real(0.0, low_open=True),
    (bj.MemorylessFriction, "slip_velocity"): bad_real(0.0, low_open=True),
    (bj.ResponseBreathing, "deflection_scale"): bad_real(0.0, low_open=True),
}


@pytest.mark.parametrize("law,field", sorted(LAWS, key=str), ids=lambda x: getattr(x, "__name__", x))
@SETTINGS
@given(data=st.data())
def test_laws_refuse_invalid_values(law, field, data, invalid_inputs):
    value = data.draw(LAWS[(law, field)])
    _refused(lambda: law(**{field: value}), f"{law.__name__}.{field}", counter=invalid_inputs,
             group="laws")


CRACK = {"blade": bad_int(0), "depth": bad_real(0.0), "location": bad_real(0.0)}
CRACK_ON_DISK = {"blade": st.integers(12, 10**6), "depth": st.floats(2.5e-3, 1.0),
                 "location": st.floats(0.095, 10.0, exclude_min=True)}


@pytest.mark.parametrize("field", sorted(CRACK))
@SETTINGS
@given(data=st.data())
def test_crack_refuses_invalid_values(field, data, invalid_inputs):
    value = data.draw(CRACK[field])
    _refused(lambda: bj.Crack(**{field: value}), f"Crack.{field}", counter=invalid_inputs,
             group="Crack")
    misfit = data.draw(CRACK_ON_DISK[field])  # fits no Crack of the default disk
    _refused(lambda: bj.crack_flexibility(bj.Disk(), bj.Crack(**{field: misfit})),
             f"Crack.{field}", counter=invalid_inputs, group="Crack")


# --- solver objects and sensors -------------------------------------------------------------

OPTIONS = {"transient_periods": st.one_of(bad_int(0), HUGE),  # huge: sample times unresolved
           "window_periods": st.one_of(bad_int(1), HUGE),
           "samples_per_period": st.one_of(bad_int(16), HUGE), "max_steps": bad_int(1, 2**63 - 1),
           # None is each one's default; above 0.1 (rtol) or 1e-3 (atol) no accuracy is controlled
           "rtol": bad_real(0.0, low_open=True, high=0.1).filter(lambda v: v is not None),
           "atol": bad_real(0.0, low_open=True, high=1e-3).filter(lambda v: v is not None),
           "solver": st.one_of(_WORDS, st.integers(), st.just(bj.Disk()),
                               # too many harmonics for the default 256 samples per period
                               st.just(bj.HarmonicBalance(harmonics=200, samples_per_period=802)))}
IMEX = {"transient_rtol": bad_real(0.0, low_open=True, high=0.1),
        "newton_iterations": bad_int(1, 100),
        # a flag: anything but True/False (numpy bools are accepted)
        "implicit_slider": st.one_of(st.just("no"), st.just(1), st.just(0.0), st.none(),
                                     st.just([True]))}


@pytest.mark.parametrize("field", sorted(OPTIONS))
@SETTINGS
@given(data=st.data())
def test_solve_options_refuse_invalid_values(field, data, invalid_inputs):
    value = data.draw(OPTIONS[field])
    _refused(lambda: bj.SolveOptions(**{field: value}), field, "IMEX", counter=invalid_inputs,
             group="SolveOptions")


@pytest.mark.parametrize("field", sorted(IMEX))
@SETTINGS
@given(data=st.data())
def test_imex_refuses_invalid_values(field, data, invalid_inputs):
    value = data.draw(IMEX[field])
    _refused(lambda: bj.IMEX(**{field: value}), field, counter=invalid_inputs, group="IMEX")


HARMONIC_BALANCE = {
    "harmonics": bad_int(1), "max_iterations": bad_int(1, 2**31 - 1),
    "slider_substeps": bad_int(1), "slider_periods": bad_int(2, 100),
    # the default 10 harmonics need an even count > 40
    "samples_per_period": st.one_of(bad_int(1), st.sampled_from([40, 41, 999])),
    "tolerance": bad_real(0.0, low_open=True, high=1e-3),
    "check_fraction": bad_real(0.0, low_open=True, high=1.0, high_open=True),
    "truncation_check": BAD_BOOL,
    "claimed": bad_int(1, 5),
    "continuation": st.one_of(_WORDS, st.none(), st.just([10.0]), st.just((3.0, 10.0)),
                              st.just((1.0,)), st.just((math.nan,)), st.just((True,)),
                              st.just((5.0, 5.0)), st.just(tuple(range(40, 10, -1))))}


def test_every_harmonic_balance_field_is_covered():
    assert set(HARMONIC_BALANCE) == {f.name for f in dataclasses.fields(bj.HarmonicBalance)}


@pytest.mark.parametrize("field", sorted(HARMONIC_BALANCE))
@SETTINGS
@given(data=st.data())
def test_harmonic_balance_refuses_invalid_values(field, data, invalid_inputs):
    value = data.draw(HARMONIC_BALANCE[field])
    _refused(lambda: bj.HarmonicBalance(**{field: value}), f"HarmonicBalance.{field}",
             counter=invalid_inputs, group="HarmonicBalance")


SENSORS = {
    (bj.WhiteNoise, "std"): bad_real(0.0), (bj.WhiteNoise, "tenon_std"): bad_real(0.0).filter(
        lambda v: v is not None),
    (bj.TipTiming, "probe_angles"): st.one_of(bad_batch(low=None),
                                              st.just(np.linspace(0.0, 6.0, 1001))),
    (bj.TipTiming, "std"): bad_real(0.0), (bj.TipTiming, "n_harmonics"): bad_int(2, 5),
}


@pytest.mark.parametrize("sensor,field", sorted(SENSORS, key=str),
                         ids=lambda x: getattr(x, "__name__", x))
@SETTINGS
@given(data=st.data())
def test_sensors_refuse_invalid_values(sensor, field, data, invalid_inputs):
    value = data.draw(SENSORS[(sensor, field)])
    kwargs = {"std": 1e-6} if sensor is bj.WhiteNoise else {"probe_angles": [0.0, 1.0]}
    kwargs[field] = value
    _refused(lambda: sensor(**kwargs), f"{sensor.__name__}.{field}", counter=invalid_inputs,
             group="sensors")
    if sensor is bj.TipTiming and field == "n_harmonics":
        n = data.draw(bad_int(1, 1000))
        _refused(lambda: bj.TipTiming.equally_spaced(n), "n_probes", counter=invalid_inputs,
                 group="sensors")


# --- entry points: simulate, sweep, montecarlo, run_cases -----------------------------------

TINY = dict(transient_periods=1, window_periods=2, samples_per_period=16)
H, L = bj.Disk().thickness, bj.Disk().length
FOLDER = st.one_of(st.integers(), st.floats(), st.booleans(), st.just(["ckpt"]), st.just(""),
                   st.just("   "), st.just({"a": 1}))

ARRAY_DISK = bj.Disk(rpm=np.array([5000.0, 6000.0]))  # for vmap; a solve takes one disk
SIMULATE = {"disk": st.one_of(st.none(), _WORDS, st.just({}), st.just(bj.Crack()),
                              st.just(ARRAY_DISK)),
            "crack": st.one_of(_WORDS, st.integers(), st.just({}), st.just(bj.Disk()),
                               st.just(bj.Crack(depth=3e-3)), st.just(bj.Crack(blade=12)),
                               st.just(bj.Crack(depth=np.array([1e-3, 2e-3])))),
            "seed": BAD_SEED,
            "options": st.one_of(_WORDS, st.just({}), st.just(bj.IMEX()), st.just(TINY)),
            "executor": st.one_of(_WORDS, st.integers(), st.just(bj.Run()),
                                  st.just(bj.DaskExecutor("tcp://127.0.0.1:9"))),
            "y0": st.one_of(_WORDS, st.just([[0.0] * 12] * 5), st.just(np.zeros((5, 11))),
                            st.just(np.full((5, 12), np.nan)), st.just(np.zeros((5, 12), complex)),
                            st.just(np.zeros((5, 12), bool))),
            **OPTIONS}
# What a message may name besides the field: the object the value belongs to, or the
# memory a size would need (the message names the sizes, e.g. "n_blades = 10000").
ALSO = ("Crack", "IMEX", "HarmonicBalance", "Disk.", "memory", "samples_per_period")


def _entry_kwargs(base: dict, field: str, value) -> dict:
    """`base` and the tiny solve sizes with `field` set to `value`; `options` replaces the
    sizes (it may not be given with them)."""
    kwargs = dict(base) if field == "options" else dict(base, **TINY)
    kwargs[field] = value
    return kwargs


@pytest.mark.parametrize("field", sorted(SIMULATE))
@SETTINGS
@given(data=st.data())
def test_simulate_refuses_invalid_values(field, data, invalid_inputs):
    kwargs = _entry_kwargs(dict(disk=bj.Disk(), crack=bj.Crack()), field,
                           data.draw(SIMULATE[field]))
    _refused(lambda: bj.simulate(**kwargs), field, *ALSO, counter=invalid_inputs,
             group="simulate")


BAD_SEEDS = st.one_of(bad_batch(integers=True), st.just([0, 2**63]),
                      st.just(range(2**63 - 1, 2**63 + 1)), st.just(range(10**15)))
DEVICES = st.sampled_from([0, -1, 1.5, True, 10**6, [], [0], "cpu", jax.devices()])
QUIET = bj.Run(progress=False)
# run= of an entry point: a Run or None; its parts are checked by their own classes (below).
BAD_RUN = st.one_of(_WORDS, st.integers(), st.just({"chunk_size": 4}), st.just(bj.LocalDevices()),
                    st.just(bj.Checkpoint("ckpt")))
SWEEP = {"depths": bad_batch(0.0, high=H, high_open=True),
         "locations": bad_batch(0.0, high=L),
         "seeds": BAD_SEEDS, "run": BAD_RUN,
         "warm_start": st.one_of(st.integers(max_value=-1), st.floats(0, 5), st.booleans(),
                                 _WORDS, st.just([2])),
         "options": st.one_of(_WORDS, st.just({}), st.just(bj.IMEX()), st.just(TINY)),
         "crack_blade": st.one_of(bad_int(0), st.integers(12, 100)),
         "detection_factor": bad_real(0.0, low_open=True),
         **OPTIONS}


@pytest.mark.parametrize("field", sorted(SWEEP))
@SETTINGS
@given(data=st.data())
def test_sweep_refuses_invalid_values(field, data, invalid_inputs):
    kwargs = _entry_kwargs(dict(depths=[1e-3], locations=[0.05], seeds=[0], run=QUIET),
                           field, data.draw(SWEEP[field]))
    _refused(lambda: bj.sweep(bj.Disk(), **kwargs), field, *ALSO, counter=invalid_inputs,
             group="sweep")


def test_a_sweep_of_an_array_disk_is_refused(invalid_inputs):
    _refused(lambda: bj.sweep(ARRAY_DISK, depths=[1e-3], locations=[0.05], run=QUIET,
                              **TINY), "sweep: Disk.rpm", counter=invalid_inputs,
             group="sweep")


MONTECARLO = {
    "depths": bad_batch(0.0, low_open=True, high=H, high_open=True),
    "locations": bad_batch(0.0, high=L), "n_seeds": st.one_of(bad_int(2), HUGE),
    "n_healthy": st.one_of(bad_int(0), HUGE),
    "base_seed": st.one_of(BAD_SEED, st.just(2**63 - 1)),  # its 2 seeds: the last is 2**63
    "noise_seed": BAD_SEED, "blade_seed": BAD_SEED, "run": BAD_RUN,
    "options": st.one_of(_WORDS, st.just({}), st.just(bj.IMEX()), st.just(TINY)),
    "crack_blade": st.one_of(bad_int(0), st.integers(12, 100)), "random_blade": BAD_BOOL,
    "false_alarm_target": bad_real(0.0, low_open=True, high=1.0, high_open=True),
    "threshold": st.one_of(NOT_FINITE, _WORDS, st.booleans(), st.just([0.1, 0.2, 0.3]),
                           st.just(["0.1"]), st.just([]), st.floats(max_value=0.0),
                           st.just([-0.1])),  # the 2x/1x indicator is >= 0
    "detection_factor": bad_real(0.0, low_open=True),
    "pod_link": st.one_of(_WORDS, st.integers(), st.none(), st.just(bj.ExactSensor())),
    "sensors": st.one_of(_WORDS.filter(bool), st.booleans(), st.floats(max_value=-1e-9),
                       st.just([None, None]), st.just([]), st.just({"type": "laser"}),
                       st.just(bj.TipTiming.equally_spaced(4))),
    **OPTIONS}


@pytest.mark.parametrize("field", sorted(MONTECARLO))
@SETTINGS
@given(data=st.data())
def test_montecarlo_refuses_invalid_values(field, data, invalid_inputs):
    kwargs = _entry_kwargs(dict(depths=[1e-3], locations=[0.05], n_seeds=2, run=QUIET),
                           field, data.draw(MONTECARLO[field]))
    names = (field, *ALSO, "sensor", "TipTiming", "WhiteNoise", "seeds")
    _refused(lambda: bj.montecarlo(bj.Disk(), **kwargs), *names, counter=invalid_inputs,
             group="montecarlo")


RUN_CASES = {"depths": bad_batch(0.0, high=H, high_open=True), "locations": bad_batch(0.0, high=L),
             "seeds": BAD_SEEDS, "blades": bad_batch(integers=True, high=12),
             "run": BAD_RUN,
             "y0": st.one_of(_WORDS, st.just([[0.0]]), st.just(np.zeros((1, 5, 11))),
                             st.just(np.full((1, 5, 12), np.nan)),
                             st.just(np.zeros((1, 5, 12), complex))),
             "options": st.one_of(st.none(), _WORDS, st.just({})),
             "measurement": st.one_of(_WORDS, st.integers(), st.just(bj.Disk())),
             "measurement_seed": bad_int(0),
             "disk": st.one_of(st.none(), st.just(bj.Crack()), st.just(ARRAY_DISK))}


@pytest.mark.parametrize("field", sorted(RUN_CASES))
@SETTINGS
@given(data=st.data())
def test_run_cases_refuses_invalid_values(field, data, invalid_inputs):
    kwargs = dict(disk=bj.Disk(), depths=[1e-3], locations=[0.05], seeds=[0], blades=[0],
                  options=bj.SolveOptions(**TINY), run=QUIET)
    kwargs[field] = data.draw(RUN_CASES[field])
    _refused(lambda: bj.run_cases(**kwargs), field, "Crack", "Disk.", counter=invalid_inputs,
             group="run_cases")


NOT_NONE = bad_int(1).filter(lambda v: v is not None)  # None is the default: every device
RUN = {(bj.Run, "chunk_size"): bad_int(1), (bj.Run, "progress"): BAD_BOOL,
       (bj.Run, "executor"): st.one_of(_WORDS, st.integers(), st.none(), st.just(bj.Disk()),
                                      st.just(bj.Checkpoint("ckpt"))),
       (bj.Run, "checkpoint"): st.one_of(_WORDS, st.integers(), st.just(bj.LocalDevices())),
       (bj.LocalDevices, "devices"): st.one_of(NOT_NONE, DEVICES),
       (bj.DaskExecutor, "scheduler"): st.one_of(st.integers(), st.floats(), st.none(),
                                                 st.just(""), st.just(["tcp://h:1"])),
       (bj.DaskExecutor, "devices_per_worker"): NOT_NONE,
       (bj.Checkpoint, "folder"): st.one_of(FOLDER, st.none()),
       (bj.Checkpoint, "recompute_stale"): BAD_BOOL}
# The other arguments of each class, valid.
RUN_VALID = {bj.Run: dict(progress=False), bj.LocalDevices: {},
             bj.DaskExecutor: dict(scheduler="tcp://127.0.0.1:9"),
             bj.Checkpoint: dict(folder="ckpt")}


@pytest.mark.parametrize("cls,field", sorted(RUN, key=str))
@SETTINGS
@given(data=st.data())
def test_run_objects_refuse_invalid_values(cls, field, data, invalid_inputs):
    """Run, its executors and its checkpoint refuse a bad value naming `Class.field`, when
    built, or (a device count beyond this machine's) when the sweep starts, before a solve."""
    value = data.draw(RUN[(cls, field)])

    def build_and_run():
        part = cls(**{**RUN_VALID[cls], field: value})
        slot = "checkpoint" if cls is bj.Checkpoint else "executor"
        run = part if cls is bj.Run else bj.Run(progress=False, **{slot: part})
        bj.sweep(bj.Disk(), depths=[1e-3], locations=[0.05], run=run, **TINY)

    _refused(build_and_run, f"{cls.__name__}.{field}", counter=invalid_inputs, group="Run")


@pytest.mark.parametrize("entry", ["sweep", "montecarlo", "run_cases", "crack_surrogate",
                                   "simulate"])
def test_removed_run_keywords_name_their_replacement(entry):
    """The six keywords `Run` replaced are refused by every entry point that took them, with a
    TypeError that names the replacement (one helper: `_run.refuses_removed_keywords`)."""
    call = {"sweep": lambda **k: bj.sweep(bj.Disk(), depths=[1e-3], locations=[0.05], **k),
            "montecarlo": lambda **k: bj.montecarlo(bj.Disk(), depths=[1e-3], locations=[0.05],
                                                    n_seeds=2, **k),
            "run_cases": lambda **k: bj.run_cases(bj.Disk(), depths=[1e-3], locations=[0.05],
                                                  seeds=[0], blades=[0],
                                                  options=bj.SolveOptions(), **k),
            "crack_surrogate": lambda **k: bj.crack_surrogate(bj.Disk(), **k),
            "simulate": lambda **k: bj.simulate(bj.Disk(), **k)}[entry]
    replaced = {"chunk_size": (4, "run=bj.Run(chunk_size=4)"),
                "progress": (False, "run=bj.Run(progress=False)"),
                "checkpoint_dir": ("ckpt", "run=bj.Run(checkpoint=bj.Checkpoint('ckpt'))"),
                "recompute_stale": (True, "recompute_stale=True))"),
                "devices": (2, "run=bj.Run(executor=bj.LocalDevices(2))"),
                "executor": ("tcp://h:1", "run=bj.Run(executor=bj.DaskExecutor('tcp://h:1'))")}
    if entry == "simulate":  # one case: the executor alone
        replaced = {"devices": (2, "executor=bj.LocalDevices(2)")}
    for name, (value, replacement) in replaced.items():
        with pytest.raises(TypeError, match=f"{entry}\\({name}=...\\) was removed") as err:
            call(**{name: value})
        assert replacement in str(err.value), str(err.value)


# The harmonic balance's own entry points. A system's shapes (eval_shape: nothing runs).
SYSTEM = jax.eval_shape(lambda: bj.assemble(bj.Disk(), bj.Crack(), 0))
SOLVE_PERIODIC = {"system": st.one_of(st.none(), _WORDS, st.just(bj.Disk())),
                  "hb": st.one_of(st.none(), _WORDS, st.just(bj.IMEX()), st.just({})),
                  "initial": st.one_of(st.just(np.zeros((2, 12, 5))), st.just(np.zeros(3)),
                                       st.just(np.zeros((2, 11, 21))))}
SENSITIVITIES = {"disk": SIMULATE["disk"],
                 "crack": st.one_of(st.none(), _WORDS, st.just(bj.Crack(depth=3e-3)),
                                    st.just(bj.Crack(depth=np.array([1e-3, 2e-3])))),
                 "seed": BAD_SEED,
                 "solver": st.one_of(_WORDS, st.integers(), st.just(bj.IMEX()),
                                     st.just(bj.HarmonicBalance(harmonics=10**5,
                                                                samples_per_period=400_002)))}


@pytest.mark.parametrize("field", sorted(SOLVE_PERIODIC))
@SETTINGS
@given(data=st.data())
def test_solve_periodic_refuses_invalid_values(field, data, invalid_inputs):
    kwargs = dict(system=SYSTEM, hb=bj.HarmonicBalance())
    kwargs[field] = data.draw(SOLVE_PERIODIC[field])
    _refused(lambda: bj.solve_periodic(**kwargs), field, counter=invalid_inputs,
             group="harmonic balance")


@pytest.mark.parametrize("field", sorted(SENSITIVITIES))
@SETTINGS
@given(data=st.data())
def test_periodic_sensitivities_refuse_invalid_values(field, data, invalid_inputs):
    kwargs = dict(disk=bj.Disk(), crack=bj.Crack())
    kwargs[field] = data.draw(SENSITIVITIES[field])
    _refused(lambda: bj.periodic_sensitivities(**kwargs), field, *ALSO,
             counter=invalid_inputs, group="harmonic balance")


def test_batches_of_unequal_length_are_refused():
    with pytest.raises(ValueError, match="one length"):
        bj.run_cases(bj.Disk(), depths=[1e-3, 1e-3], locations=[0.05], seeds=[0], blades=[0],
                     options=bj.SolveOptions(**TINY))


# --- every key of the TOML files -------------------------------------------------------------


def _toml(value) -> str:
    """A TOML literal of `value`; None is left out by the callers (TOML has no null)."""
    if isinstance(value, (bool, np.bool_)):
        return "true" if value else "false"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        v = float(value)
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, datetime.date):
        return value.isoformat()
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{json.dumps(str(k))} = {_toml(v)}" for k, v in value.items()) + "}"
    raise TypeError(value)


def _tomlable(value) -> bool:
    try:
        _toml(value)
    except TypeError:
        return False
    return True


BAD_TOML = st.one_of(
    _WORDS, st.booleans(), st.lists(st.floats(0.1, 1.0), max_size=2), st.just(datetime.date(2019, 5, 27)),
    st.just({"x": 1}), NOT_FINITE, st.floats(-10.0, 0.0), st.integers(-10, 0), st.just(2.5))


def _toml_values(strategy):
    """The invalid values a TOML file can hold (TOML has no None, complex or mixed arrays)."""
    return strategy.filter(_tomlable)


# [disk] keys: every Disk field (its Python strategy, as TOML), and every law key.
TOML_DISK = {k: _toml_values(v) for k, v in DISK_FIELDS.items()
             if k not in ("tenon_law", "gap_law", "shroud_law", "breathing_law")}
TOML_DISK.update({k: _toml_values(BAD_TOML) for k in ("tenon_law", "gap_law", "shroud_law",
                                                       "breathing_law")})
TOML_LAWS = {("shroud_law", "JenkinsElement", "exponent"): bad_real(1.0),
             ("shroud_law", "MemorylessFriction", "sharpness"): bad_real(0.0, low_open=True),
             ("shroud_law", "MemorylessFriction", "slip_velocity"): bad_real(0.0, low_open=True),
             ("tenon_law", "MacroslipFriction", "slip_velocity"): bad_real(0.0, low_open=True),
             ("gap_law", "UnilateralSpring", "smoothing"): bad_real(0.0, low_open=True),
             ("breathing_law", "ResponseBreathing", "deflection_scale"):
                 bad_real(0.0, low_open=True),
             ("shroud_law", "JenkinsElement", "stiffness"): st.just(1.0),  # no such field
             ("shroud_law", None, "type"): st.one_of(_WORDS, st.integers(), st.just(["Jenkins"]))}
TOML_SWEEP = {k: _toml_values(SWEEP[k]) for k in ("depths", "locations", "seeds", "crack_blade",
                                                  "detection_factor")}
# The run's keys of a study table (cli._run_of makes the Run): checked by Run and Checkpoint.
TOML_RUN = {"chunk_size": _toml_values(RUN[(bj.Run, "chunk_size")]),
            "checkpoint_dir": _toml_values(FOLDER)}
TOML_SWEEP.update(TOML_RUN)
TOML_SOLVE = {k: _toml_values(OPTIONS[k]) for k in OPTIONS if k != "solver"}
TOML_SOLVE["solver"] = st.one_of(st.integers(), st.just("rk4"), st.just(["IMEX"]), st.booleans())
TOML_MONTECARLO = {k: _toml_values(MONTECARLO[k]) for k in cli._MONTECARLO_KEYS
                   if k in MONTECARLO}
TOML_MONTECARLO.update(TOML_RUN)
TOML_MONTECARLO["pod_link"] = st.one_of(_WORDS, st.integers(), st.just(["logit"]))
TOML_SENSORS = {("white_noise", "std"): bad_real(0.0), ("white_noise", "tenon_std"): bad_real(0.0),
                ("tip_timing", "probes"): bad_int(1), ("tip_timing", "probe_angles"):
                    bad_batch(low=None), ("tip_timing", "std"): bad_real(0.0),
                ("tip_timing", "n_harmonics"): bad_int(2, 5),
                ("exact", "std"): st.just(1e-6),  # no such field
                (None, "type"): st.one_of(_WORDS, st.integers(), st.just(["exact"]))}


def test_every_toml_key_is_covered():
    assert set(TOML_MONTECARLO) == cli._MONTECARLO_KEYS
    assert set(TOML_SOLVE) == set(_solve.SOLVE_FIELDS)
    assert set(TOML_SWEEP) == {"depths", "locations", "seeds", "crack_blade", "chunk_size",
                               "checkpoint_dir", "detection_factor"}
    assert set(TOML_DISK) == {f.name for f in dataclasses.fields(bj.Disk)}
    law_fields = {(key, cls.__name__, f.name) for key, cls in (
        ("shroud_law", bj.JenkinsElement), ("shroud_law", bj.MemorylessFriction),
        ("tenon_law", bj.MacroslipFriction), ("gap_law", bj.UnilateralSpring),
        ("breathing_law", bj.ResponseBreathing)) for f in dataclasses.fields(cls)}
    assert law_fields <= set(TOML_LAWS)
    sensor_fields = {("white_noise", f.name) for f in dataclasses.fields(bj.WhiteNoise)} | {
        ("tip_timing", f.name) for f in dataclasses.fields(bj.TipTiming)} | {("tip_timing",
                                                                            "probes")}
    assert sensor_fields <= set(TOML_SENSORS)


SOLVE_BASE = {"transient_periods": "1", "window_periods": "2", "samples_per_period": "16"}
SWEEP_BASE = {"sweep": {"depths": "[1e-3]", "locations": "[0.05]"}, "solve": SOLVE_BASE}
MC_BASE = {"montecarlo": {"depths": "[1e-3]", "locations": "[0.05]", "n_seeds": "2"},
           "solve": SOLVE_BASE}


def _config(base: dict, table: str | None = None, key: str | None = None, value=None) -> str:
    """TOML text of `base` ({table: {key: literal}}) with `key` of `table` set to `value`."""
    tables = {name: dict(body) for name, body in base.items()}
    if table is not None:
        tables.setdefault(table, {})[key] = _toml(value)
    return "".join(f"[{name}]\n" + "".join(f"{k} = {v}\n" for k, v in body.items())
                   for name, body in tables.items())


def _sweep_args(path, out):
    return argparse.Namespace(config=path, out=out, chunk_size=None, no_progress=True,
                              recompute_stale=False, transient_periods=None, window_periods=None,
                              samples_per_period=None, solver=None, rtol=None)


def _run_sweep_config(tmp_path_factory, text):
    folder = tmp_path_factory.mktemp("toml")
    (folder / "c.toml").write_text(text)
    return cli._sweep_config(_sweep_args(folder / "c.toml", folder / "out"))


@pytest.mark.parametrize("table,key", sorted(
    [("disk", k) for k in TOML_DISK] + [("sweep", k) for k in TOML_SWEEP]
    + [("solve", k) for k in TOML_SOLVE]))
@SETTINGS
@given(data=st.data())
def test_sweep_toml_refuses_invalid_values(table, key, data, tmp_path_factory, invalid_inputs):
    strategy = {"disk": TOML_DISK, "sweep": TOML_SWEEP, "solve": TOML_SOLVE}[table][key]
    text = _config(SWEEP_BASE, table, key, data.draw(strategy))
    _refused(lambda: _run_sweep_config(tmp_path_factory, text), key, "Crack",
             counter=invalid_inputs, group="TOML")


@pytest.mark.parametrize("law,cls,key", sorted(TOML_LAWS, key=str))
@SETTINGS
@given(data=st.data())
def test_toml_law_tables_refuse_invalid_values(law, cls, key, data, invalid_inputs):
    value = data.draw(_toml_values(TOML_LAWS[(law, cls, key)]))
    body = (f'type = "{cls}"\n' if cls else "") + f"{key} = {_toml(value)}\n"
    table = tomllib.loads(f"[disk.{law}]\n{body}")["disk"]
    _refused(lambda: cli.disk_from_table(table), key, law, counter=invalid_inputs, group="TOML")


@pytest.mark.parametrize("key", sorted(TOML_MONTECARLO))
@SETTINGS
@given(data=st.data())
def test_montecarlo_toml_refuses_invalid_values(key, data, invalid_inputs):
    value = data.draw(TOML_MONTECARLO[key])
    config = tomllib.loads(_config(MC_BASE, "montecarlo", key, value))

    def load_and_run():
        disk, kwargs = cli.montecarlo_kwargs(config, "c.toml")
        run = cli._run_of(argparse.Namespace(no_progress=True), kwargs)
        bj.montecarlo(disk, run=run, **kwargs)

    _refused(load_and_run, key, "Crack", "sensors", counter=invalid_inputs, group="TOML")


@pytest.mark.parametrize("kind,key", sorted(TOML_SENSORS, key=str))
@SETTINGS
@given(data=st.data())
def test_toml_sensor_tables_refuse_invalid_values(kind, key, data, invalid_inputs):
    value = data.draw(_toml_values(TOML_SENSORS[(kind, key)]))
    extra = "" if kind is None else f'type = "{kind}"\n'
    if kind == "white_noise" and key != "std":
        extra += "std = 1e-6\n"
    if kind == "tip_timing" and key not in ("probes", "probe_angles"):
        extra += "probes = 12\n"
    text = _config(MC_BASE) + f"[[sensors]]\n{extra}{key} = {_toml(value)}\n"
    config = tomllib.loads(text)
    _refused(lambda: cli.montecarlo_kwargs(config, "c.toml"), key, "sensor",
             counter=invalid_inputs, group="TOML")


@pytest.mark.parametrize("table,value,name", [
    ("disk", 5, "disk"), ("sweep", [1], "sweep"), ("solve", "fast", "solve"),
    ("output", 3, "output"), ("output", {"folder": 3}, "folder"),
    ("output", {"folder": ["a"]}, "folder"), ("output", {"folder": ""}, "folder"),
    ("output", {"name": "x"}, "output")])
def test_toml_tables_of_the_wrong_kind_are_refused(table, value, name, tmp_path,
                                                   invalid_inputs, monkeypatch):
    monkeypatch.chdir(tmp_path)  # the default output folder would be created here
    base = {k: v for k, v in SWEEP_BASE.items() if k != table}
    text = f"{table} = {_toml(value)}\n" + _config(base)
    (tmp_path / "c.toml").write_text(text)
    _refused(lambda: cli._sweep_config(_sweep_args(tmp_path / "c.toml", None)), name,
             counter=invalid_inputs, group="TOML")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.toml"]  # nothing was created


GROUPS = ("Disk", "laws", "Crack", "SolveOptions", "IMEX", "HarmonicBalance", "sensors",
          "simulate", "sweep", "montecarlo", "run_cases", "Run", "harmonic balance", "TOML")


def test_the_count_of_invalid_inputs(invalid_inputs):
    """Runs last in this file: every group was tried, some 1300 inputs in all (1318 on
    2026-12-19; the counts are printed at the end of the session)."""
    if not all(invalid_inputs[g] for g in GROUPS):
        pytest.skip("only part of this file ran")
    assert sum(invalid_inputs[g] for g in GROUPS) >= 1250, dict(invalid_inputs)
