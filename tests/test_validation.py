"""Input validation of Disk and Crack (MODEL.md §1, §3; STYLE.md: messages name the value,
the bound and the unit)."""

import math
import re

import numpy as np
import pytest

import bladejax

# Float fields of Disk and whether zero is a meaningful value. Zero is meaningless for the
# geometry of the trunk, its material, the tenon mass and the speed; zero friction, stiffness of
# the supports and contacts, gaps, damping, mistuning, force and disk radius are legitimate limits.
POSITIVE = ("length", "width", "thickness", "rpm", "youngs_modulus", "density", "tenon_mass")
ZERO_OK = ("disk_radius", "force_amplitude", "damping_ratio", "tenon_damping", "tenon_stiffness",
           "coupling_stiffness", "tenon_friction", "tenon_normal_load", "shroud_friction",
           "shroud_normal_load", "shroud_stiffness", "gap_left", "gap_right", "mistuning_std")
ALL_FLOAT = POSITIVE + ZERO_OK + ("poisson_ratio",)

_NUMBER = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")


def _numbers(message):
    return [float(x) for x in _NUMBER.findall(message)]


def _names_number(message, value):
    if math.isnan(value):
        return "nan" in message.lower()
    if math.isinf(value):
        return "inf" in message.lower() or "∞" in message
    return any(math.isclose(x, value, rel_tol=1e-6, abs_tol=1e-300) for x in _numbers(message))


def _names_interval(message, low, high):
    """The message writes an interval from `low` to `high` (numbers, or inf)."""
    high_pattern = r"(?:inf|∞)" if math.isinf(high) else _NUMBER.pattern
    for match in re.finditer(r"[\[(]\s*(" + _NUMBER.pattern + r")\s*,\s*(" + high_pattern
                             + r")\s*[\])]", message):
        lo = float(match.group(1))
        hi = math.inf if math.isinf(high) else float(match.group(2))
        if math.isclose(lo, low, abs_tol=1e-300) and math.isclose(hi, high, rel_tol=1e-6):
            return True
    return False


def _assert_message(excinfo, field, value, low=None, high=None, *, or_high=None):
    """The message names the field, the value and the interval [low, high] (or [low, or_high])."""
    message = str(excinfo.value)
    assert field in message, message
    assert _names_number(message, value), message
    if low is not None:
        assert _names_interval(message, low, high) or (
            or_high is not None and _names_interval(message, low, or_high)), message


@pytest.mark.parametrize("field", ALL_FLOAT)
def test_negative_values_are_rejected(field):
    with pytest.raises(ValueError) as excinfo:
        bladejax.Disk(**{field: -0.7})
    high = 0.5 if field == "poisson_ratio" else math.inf
    _assert_message(excinfo, field, -0.7, 0.0, high)


@pytest.mark.parametrize("field", POSITIVE)
def test_zero_is_rejected_where_meaningless(field):
    with pytest.raises(ValueError) as excinfo:
        bladejax.Disk(**{field: 0.0})
    _assert_message(excinfo, field, 0.0, 0.0, math.inf)
    assert "(0" in str(excinfo.value)  # an open lower bound


@pytest.mark.parametrize("field", ZERO_OK + ("poisson_ratio",))
def test_zero_is_allowed_where_meaningful(field):
    disk = bladejax.Disk(**{field: 0.0})
    assert getattr(disk, field) == 0.0
    # ... and the disk can be assembled into finite arrays.
    system = bladejax.assemble(disk, bladejax.Crack(), seed=0)
    assert np.all(np.isfinite(np.asarray(system.open_stiffness)))


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf], ids=["nan", "inf", "-inf"])
@pytest.mark.parametrize("field", ALL_FLOAT)
def test_non_finite_values_are_rejected(field, bad):
    with pytest.raises(ValueError) as excinfo:
        bladejax.Disk(**{field: bad})
    _assert_message(excinfo, field, bad)


@pytest.mark.parametrize("field", ["length", "gap_left"])
def test_non_finite_message_names_the_range(field):
    with pytest.raises(ValueError) as excinfo:
        bladejax.Disk(**{field: math.nan})
    _assert_message(excinfo, field, math.nan, 0.0, math.inf)


@pytest.mark.parametrize("nu", [0.5, 0.7])
def test_poisson_ratio_below_one_half(nu):
    with pytest.raises(ValueError) as excinfo:
        bladejax.Disk(poisson_ratio=nu)
    _assert_message(excinfo, "poisson_ratio", nu, 0.0, 0.5)
    assert bladejax.Disk(poisson_ratio=0.49).poisson_ratio == 0.49


@pytest.mark.parametrize("n", [1, 0, -3])
def test_too_few_blades(n):
    with pytest.raises(ValueError) as excinfo:
        bladejax.Disk(n_blades=n)
    _assert_message(excinfo, "n_blades", float(n), 2.0, 10_000)
    assert bladejax.Disk(n_blades=2).n_blades == 2


def test_integer_fields_must_be_integers():
    with pytest.raises(TypeError, match="n_blades"):  # a float is the wrong type, even 12.0
        bladejax.Disk(n_blades=12.5)
    with pytest.raises(ValueError, match="engine_order"):
        bladejax.Disk(engine_order=0)


# --- Crack -----------------------------------------------------------------------------------

DISK = bladejax.Disk()


@pytest.mark.parametrize("depth", [-1e-4, 2.5e-3, 3.0e-3, math.nan, math.inf],
                         ids=["negative", "through", "deeper", "nan", "inf"])
def test_crack_depth_outside_range(depth):
    with pytest.raises(ValueError) as excinfo:
        bladejax.Crack(depth=depth).validate(DISK)
    if math.isfinite(depth):
        # A negative depth is caught when the Crack is built, before the disk (and so H) is
        # known: there the range may read [0, inf).
        _assert_message(excinfo, "depth", depth, 0.0, DISK.thickness,
                        or_high=math.inf if depth < 0 else None)
    else:
        _assert_message(excinfo, "depth", depth)


def test_crack_depth_bound_follows_the_disk():
    thick = bladejax.Disk(thickness=0.004)
    bladejax.Crack(depth=3.0e-3).validate(thick)  # fine on a thicker blade
    with pytest.raises(ValueError) as excinfo:
        bladejax.Crack(depth=4.2e-3).validate(thick)
    _assert_message(excinfo, "depth", 4.2e-3, 0.0, 0.004)


@pytest.mark.parametrize("location", [-0.01, 0.0951, 0.2], ids=["negative", "past-root", "far"])
def test_crack_location_outside_range(location):
    with pytest.raises(ValueError) as excinfo:
        bladejax.Crack(location=location).validate(DISK)
    _assert_message(excinfo, "location", location, 0.0, DISK.length,
                    or_high=math.inf if location < 0 else None)


def test_crack_valid_edges():
    for crack in (bladejax.Crack(depth=0.0), bladejax.Crack(depth=0.999 * DISK.thickness),
                  bladejax.Crack(location=0.0), bladejax.Crack(location=DISK.length),
                  bladejax.Crack(blade=DISK.n_blades - 1)):
        assert crack.validate(DISK) is crack


@pytest.mark.parametrize("blade", [-1, 12, 13, 1.5], ids=["negative", "N", "N+1", "fractional"])
def test_crack_blade_outside_range(blade):
    # a fractional index is the wrong type (TypeError); the others the wrong value
    with pytest.raises(TypeError if isinstance(blade, float) else ValueError) as excinfo:
        bladejax.Crack(blade=blade).validate(DISK)
    message = str(excinfo.value)
    assert "blade" in message and _names_number(message, blade), message
    # The range [0, N) is named, as [0, N), [0, 12) or [0, 11].
    assert re.search(r"\[\s*0\s*,\s*(N|12|11)\s*[\])]", message), message


def test_crack_blade_bound_follows_the_disk():
    small = bladejax.Disk(n_blades=4)
    bladejax.Crack(blade=3).validate(small)
    with pytest.raises(ValueError, match="blade"):
        bladejax.Crack(blade=4).validate(small)


# --- the public mechanics functions refuse a crack that does not fit (issue 10 point 2) --------

_MISFITS = [  # (crack, field, value, low, high, unit)
    (dict(depth=3e-3, location=0.05), "depth", 3e-3, 0.0, DISK.thickness, "m"),
    (dict(depth=2.5e-3, location=0.05), "depth", 2.5e-3, 0.0, DISK.thickness, "m"),
    (dict(depth=1e-3, location=0.2), "location", 0.2, 0.0, DISK.length, "m"),
    (dict(blade=12), "blade", 12, 0.0, 12.0, "blades"),
]
_PUBLIC = {
    "crack_flexibility": lambda disk, crack: bladejax.crack_flexibility(disk, crack),
    "open_crack_stiffness": lambda disk, crack: bladejax.open_crack_stiffness(disk, crack, 2e4),
    "assemble": lambda disk, crack: bladejax.assemble(disk, crack, seed=0),
    # breathing_stiffness takes the system assemble built: the crack is checked there
    "breathing_stiffness": lambda disk, crack: bladejax.breathing_stiffness(
        0.0, bladejax.assemble(disk, crack, seed=0)),
}


@pytest.mark.parametrize("name", sorted(_PUBLIC))
@pytest.mark.parametrize("crack,field,value,low,high,unit", _MISFITS,
                         ids=["deeper", "through", "past-root", "blade-N"])
def test_public_mechanics_refuse_a_crack_that_does_not_fit(name, crack, field, value, low, high,
                                                           unit):
    with pytest.raises(ValueError) as excinfo:
        _PUBLIC[name](DISK, bladejax.Crack(**crack))
    _assert_message(excinfo, f"Crack.{field}", value, low, high)
    assert unit in str(excinfo.value)


def test_crack_compliance_refuses_a_depth_that_does_not_fit():
    with pytest.raises(ValueError) as excinfo:
        bladejax.crack_compliance(DISK, 3e-3)  # a ≥ H gave NaN
    _assert_message(excinfo, "depth", 3e-3, 0.0, DISK.thickness)
    assert " m" in str(excinfo.value)
    with pytest.raises(ValueError, match=r"gamma = 1.0 is out of range: allowed \[0, 1\)"):
        bladejax.tada_factor(1.0)


def test_public_mechanics_accept_what_fits_also_under_jit_and_vmap():
    import jax
    import jax.numpy as jnp

    crack = bladejax.Crack(blade=11, depth=0.999 * DISK.thickness, location=DISK.length)
    assert np.isfinite(float(bladejax.crack_flexibility(DISK, crack)))
    # traced values cannot be checked: the public functions pass them through, documented
    depths = jnp.asarray([0.5e-3, 1.3e-3])
    flex = jax.vmap(lambda a: bladejax.crack_flexibility(DISK, bladejax.Crack(depth=a)))(depths)
    np.testing.assert_allclose(
        flex, [float(bladejax.crack_flexibility(DISK, bladejax.Crack(depth=float(a))))
               for a in depths], rtol=1e-12)
    jitted = jax.jit(lambda a: bladejax.crack_flexibility(DISK, bladejax.Crack(depth=a)))
    np.testing.assert_allclose(jitted(1.3e-3), bladejax.crack_flexibility(DISK, bladejax.Crack()),
                               rtol=1e-12)


# --- issue 22.7: what still got through (tolerances, sizes, seeds, precision) ------------------

from bladejax import _validate  # noqa: E402
from bladejax._engine import _batch, _solve  # noqa: E402
from bladejax._solvers import _harmonic  # noqa: E402


class _Solved(Exception):
    """The input passed every check and reached the solve (replaced by this trap)."""


@pytest.fixture
def trapped(monkeypatch):
    """No solve can run: passing the checks raises _Solved (nothing compiles)."""
    def trap(*args, **kwargs):
        raise _Solved

    monkeypatch.setattr(_batch, "_chunk_outputs", trap)  # simulate's solve
    monkeypatch.setattr(_batch, "_chunk_features", trap)
    monkeypatch.setattr(_harmonic, "_sensitivities", trap)


TINY = dict(transient_periods=1, window_periods=2, samples_per_period=16)


@pytest.mark.parametrize("kwargs,field,value,low,high", [
    (dict(rtol=2.0), "rtol", 2.0, 0.0, 0.1), (dict(rtol=0.11), "rtol", 0.11, 0.0, 0.1),
    (dict(atol=1.1e-3), "atol", 1.1e-3, 0.0, 1e-3),
    (dict(solver=None, rtol=1e-4, atol=0.5), "atol", 0.5, 0.0, 1e-3)])
def test_tolerances_have_upper_bounds(kwargs, field, value, low, high, trapped):
    with pytest.raises(ValueError) as excinfo:
        bladejax.simulate(DISK, bladejax.Crack(), **TINY, **kwargs)
    _assert_message(excinfo, field, value, low, high)
    assert "accuracy" in str(excinfo.value) or "response" in str(excinfo.value)
    with pytest.raises(_Solved):  # the bounds themselves are allowed
        bladejax.simulate(DISK, bladejax.Crack(), rtol=0.1, atol=1e-3, **TINY)


def test_other_tolerances_have_upper_bounds():
    with pytest.raises(ValueError) as excinfo:
        bladejax.IMEX(transient_rtol=0.5)
    _assert_message(excinfo, "transient_rtol", 0.5, 0.0, 0.1)
    assert bladejax.IMEX(transient_rtol=0.1).transient_rtol == 0.1
    with pytest.raises(ValueError) as excinfo:
        bladejax.HarmonicBalance(tolerance=0.5)
    _assert_message(excinfo, "tolerance", 0.5, 0.0, 1e-3)
    for kwargs, field in ((dict(max_iterations=2**31), "max_iterations"),
                          (dict(slider_periods=101), "slider_periods"),
                          (dict(continuation=tuple(range(30, 8, -1))), "continuation")):
        with pytest.raises(ValueError, match=f"HarmonicBalance.{field} = .* allowed"):
            bladejax.HarmonicBalance(**kwargs)
    with pytest.raises(ValueError, match=r"newton_iterations = 101 .*\[1, 100\]"):
        bladejax.IMEX(newton_iterations=101)


@pytest.mark.parametrize("call", [
    lambda: bladejax.simulate(DISK, bladejax.Crack(), seed=2**70, **TINY),
    lambda: bladejax.simulate(DISK, bladejax.Crack(), seed=2**63, **TINY),
    lambda: bladejax.sweep(DISK, depths=[1e-3], locations=[0.05], seeds=[0, 2**63],
                           run=bladejax.Run(progress=False), **TINY),
    lambda: bladejax.montecarlo(DISK, depths=[1e-3], locations=[0.05], n_seeds=2,
                                base_seed=2**63 - 1, run=bladejax.Run(progress=False), **TINY),
    lambda: bladejax.montecarlo(DISK, depths=[1e-3], locations=[0.05], n_seeds=2,
                                noise_seed=2**64, run=bladejax.Run(progress=False), **TINY),
    lambda: bladejax.run_cases(DISK, depths=[1e-3], locations=[0.05], seeds=[0], blades=[0],
                               options=bladejax.SolveOptions(**TINY), measurement_seed=2**63),
    lambda: bladejax.assemble(DISK, None, seed=2**70),
    lambda: bladejax.mistuned_stiffness(DISK, np.uint64(2**63)),
], ids=["simulate-2**70", "simulate-2**63", "sweep", "montecarlo-last-seed", "noise_seed",
        "measurement_seed", "assemble", "mistuned_stiffness"])
def test_seeds_are_refused_outside_int64(call, trapped):
    with pytest.raises(ValueError) as excinfo:  # was a raw OverflowError
        call()
    message = str(excinfo.value)
    assert "seed" in message and str(2**63) in message and "PRNGKey" in message, message


def test_the_largest_seed_is_accepted_and_draws_its_own_disk(trapped):
    with pytest.raises(_Solved):
        bladejax.simulate(DISK, bladejax.Crack(), seed=2**63 - 1, **TINY)
    # All 64 bits of a seed are used: the bound is not 2**32.
    k = [np.asarray(bladejax.mistuned_stiffness(DISK, s)) for s in (0, 2**32, 2**63 - 1)]
    assert not np.array_equal(k[0], k[1]) and not np.array_equal(k[0], k[2])


def test_fits_in_memory_refuses_only_beyond_the_machine():
    assert _validate.fits_in_memory("job", 2**30, "x", memory=2**30) == 2**30
    with pytest.raises(ValueError) as excinfo:
        _validate.fits_in_memory("job", 2**30 + 1, "a window", memory=2**30)
    message = str(excinfo.value)
    assert "job would need at least 1 GiB" in message and "(a window)" in message, message
    assert "this machine has 1 GiB" in message and "allowed" in message, message
    memory = _validate.machine_memory()  # what the messages below name
    assert memory is not None and memory > 2**28


@pytest.mark.parametrize("call,says", [
    (lambda: bladejax.simulate(DISK, bladejax.Crack(), samples_per_period=2**40),
     "samples_per_period = 16 x 1099511627776 samples"),
    (lambda: bladejax.simulate(bladejax.Disk(n_blades=10_000), None, samples_per_period=2**16),
     "n_blades = 10000 blades"),
    (lambda: bladejax.sweep(DISK, depths=np.linspace(1e-4, 2e-3, 10**4),
                            locations=np.linspace(0.0, 0.09, 10**4), seeds=range(100),
                            run=bladejax.Run(progress=False), **TINY),
     "len(seeds) x (1 + len(depths) x len(locations)) = 10000000100 case(s)"),
    (lambda: bladejax.montecarlo(DISK, depths=[1e-3], locations=[0.05], n_seeds=10**15,
                                 run=bladejax.Run(progress=False), **TINY),
     "n_seeds x (1 + len(depths) x len(locations)) + n_healthy = 2000000000000000 case(s) x 2 "
     "readings"),
    (lambda: bladejax.sweep(DISK, depths=[1e-3], locations=[0.05], seeds=range(10**12),
                            run=bladejax.Run(progress=False), **TINY),
     "len(seeds) = 1000000000000 entries"),
    (lambda: bladejax.simulate(DISK, None, solver=bladejax.HarmonicBalance(
        harmonics=10**5, samples_per_period=4 * 10**5 + 2), samples_per_period=2 * 10**5 + 2,
        window_periods=2), "2 x 200002 samples"),
    (lambda: bladejax.periodic_sensitivities(DISK, bladejax.Crack(), solver=bladejax.
                                             HarmonicBalance(harmonics=10**5,
                                                             samples_per_period=4 * 10**5 + 2)),
     "100000 harmonics"),
], ids=["samples_per_period", "n_blades", "sweep-grid", "montecarlo-n_seeds", "seeds-range",
        "harmonic-balance", "periodic_sensitivities"])
def test_sizes_that_cannot_fit_are_refused_before_allocating(call, says, trapped):
    with pytest.raises(ValueError) as excinfo:  # was a raw MemoryError (or an allocation)
        call()
    message = str(excinfo.value)
    assert "would need at least" in message and says in message, message
    assert f"this machine has {_validate._bytes(_validate.machine_memory())}" in message, message


def test_sizes_with_bounds_of_their_own():
    with pytest.raises(ValueError) as excinfo:  # was accepted (a solve would allocate it)
        bladejax.Disk(n_blades=10**12)
    _assert_message(excinfo, "n_blades", 1e12, 2.0, 10_000)
    assert bladejax.Disk(n_blades=10_000).n_blades == 10_000
    with pytest.raises(ValueError, match=r"= 16000000000000000000000000000032 .* 2\*\*40"):
        bladejax.SolveOptions(transient_periods=10**30, window_periods=2, samples_per_period=16)
    with pytest.raises(ValueError, match=r"max_steps = 2\*\*70|max_steps = 1180591620717411303424"):
        bladejax.SolveOptions(max_steps=2**70)
    with pytest.raises(ValueError, match=r"n_probes = 1000000000000 .*\[1, 1000\]"):
        bladejax.TipTiming.equally_spaced(10**12)


# The precision decision (issue 22.7): every solving entry point refuses float32, before
# anything is compiled, and leaves the user's setting alone. The test process has x64 on
# (conftest.py), so this runs in a fresh interpreter with jax's default, float32.
_FLOAT32 = r"""
import json, time
import jax
import bladejax as bj
from bladejax._engine import _batch, _solve
from bladejax._solvers import _harmonic

def trap(*args, **kwargs):
    raise SystemExit("a float32 solve got past the precision check")

_batch._chunk_outputs = _batch._chunk_features = _harmonic._sensitivities = trap
_harmonic._continued = trap
disk, crack = bj.Disk(), bj.Crack(blade=0, depth=1.3e-3, location=0.065)
calls = {
    "simulate": lambda: bj.simulate(disk, crack, seed=0),
    "sweep": lambda: bj.sweep(disk, depths=[1.3e-3], locations=[0.065],
                              run=bj.Run(progress=False)),
    "montecarlo": lambda: bj.montecarlo(disk, depths=[1.3e-3], locations=[0.065], n_seeds=2,
                                        run=bj.Run(progress=False)),
    "run_cases": lambda: bj.run_cases(disk, depths=[1.3e-3], locations=[0.065], seeds=[0],
                                      blades=[0], options=bj.SolveOptions(),
                                      run=bj.Run(progress=False)),
    "periodic_sensitivities": lambda: bj.periodic_sensitivities(disk, crack),
    # The system's shapes only (eval_shape traces, nothing runs or compiles).
    "solve_periodic": lambda: bj.solve_periodic(
        jax.eval_shape(lambda: bj.assemble(disk, crack, 0)), bj.HarmonicBalance()),
}
out = {"x64_before": bool(jax.config.jax_enable_x64)}
for name, call in calls.items():
    try:
        call()
        out[name] = "accepted"
    except RuntimeError as err:
        out[name] = str(err)
out["x64_after"] = bool(jax.config.jax_enable_x64)
print(json.dumps(out))
"""


def test_float32_solves_are_refused_at_every_entry_point():
    import json
    import os
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if k != "JAX_ENABLE_X64"}
    proc = subprocess.run([sys.executable, "-c", _FLOAT32], capture_output=True, text=True,
                          env=env, timeout=120)
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out.pop("x64_before") is False and out.pop("x64_after") is False  # left alone
    for entry, message in out.items():
        assert message.startswith(f"{entry}: jax computes in float32"), (entry, message)
        assert 'jax.config.update("jax_enable_x64", True)' in message, message
