"""The one serialisation of the configuration objects (`_config.py`, issue 23 item 4): every
registered class round trips through `to_dict` / `from_dict` (and JSON, and the flat netCDF
attributes), unknown classes and fields are refused by name, and the attributes of results
files written before it still load. No solves."""

import json

import diffrax
import numpy as np
import pytest

import bladejax as bj
from bladejax import _config
from bladejax._io import _netcdf

# One object of every registered class, each with values other than its defaults.
EXAMPLES = [
    bj.MacroslipFriction(slip_velocity=3e-5),
    bj.UnilateralSpring(smoothing=2e-8),
    bj.JenkinsElement(exponent=300.0),
    bj.MemorylessFriction(sharpness=40.0, slip_velocity=2e-3),
    bj.CosineBreathing(),
    bj.ResponseBreathing(deflection_scale=2e-5),
    bj.Disk(n_blades=6, engine_order=2, rpm=4000.0, spin_softening=True, crack_base="static",
            tenon_law=bj.MacroslipFriction(slip_velocity=3e-5),
            shroud_law=bj.MemorylessFriction(sharpness=40.0),
            breathing_law=bj.ResponseBreathing(deflection_scale=2e-5)),
    bj.Crack(blade=2, depth=1e-3, location=0.05),
    bj.IMEX(transient_rtol=2e-3, newton_iterations=4, implicit_slider=True),
    bj.PeriodicIMEX(memory=5, tolerance=1e-5, certificate=0.4, assumed_contraction=0.8,
                    check_periods=3, stall_periods=7, max_tightenings=1, linear_start=False,
                    newton_iterations=4,
                    implicit_slider=True),
    bj.HarmonicBalance(harmonics=7, samples_per_period=64, tolerance=1e-8, max_iterations=30,
                       slider_substeps=2, slider_periods=3, continuation=(5.0, 2.0),
                       truncation_check=False, check_fraction=0.3, claimed=3),
    bj.SolveOptions(solver=diffrax.Dopri8()).solver,  # a DiffraxSolver
    bj.SolveOptions(7, 2, 32, bj.PeriodicIMEX(memory=5), 1e-4, 1e-8, 1000),
    bj.ExactSensor(),
    bj.WhiteNoise(1e-6, tenon_std=2e-6),
    bj.TipTiming(probe_angles=(0.0, 0.5, 1.5, 2.5, 4.0), std=1e-7, n_harmonics=3),
    bj.LogLogisticLink(),
    bj.LogNormalLink(),
]


def test_the_examples_cover_every_registered_class():
    assert {type(x) for x in EXAMPLES} == set(_config._NAMES)


@pytest.mark.parametrize("obj", EXAMPLES, ids=lambda x: type(x).__name__)
def test_every_configuration_class_round_trips(obj):
    d = _config.to_dict(obj)
    # plain values only: the same through JSON, and through the flat netCDF attributes
    assert json.loads(json.dumps(d)) == d
    again = _config.from_dict(d)
    assert type(again) is type(obj) and again == obj
    assert _config.from_dict(json.loads(json.dumps(d))) == obj
    attrs = _config.flatten(d, "x")
    assert all(isinstance(v, (int, float, str)) for v in attrs.values())
    # as read back from a netCDF file: numpy scalars
    read = {k: v if isinstance(v, str) else np.asarray(v)[()] for k, v in attrs.items()}
    assert _config.from_dict(_config.unflatten(read, "x", d["type"])) == obj


def test_unknown_classes_and_fields_are_refused_by_name():
    with pytest.raises(ValueError, match=r"type = 'Coulomb': allowed .*JenkinsElement, "
                                         r"MemorylessFriction"):
        _config.from_dict({"type": "Coulomb"}, bj.AbstractShroudLaw)
    # a registered class of the wrong kind is refused the same way
    with pytest.raises(ValueError, match=r"\[disk.shroud_law\] type = 'IMEX': allowed "):
        _config.from_dict({"type": "Disk", "shroud_law": {"type": "IMEX"}}, where="[disk]")
    with pytest.raises(ValueError, match=r"JenkinsElement has no field 'exponnent'; allowed: "
                                         r"exponent\."):
        _config.from_dict({"type": "JenkinsElement", "exponnent": 300.0})
    with pytest.raises(ValueError, match=r"sensor exact has no field 'std'; allowed: none"):
        _config.from_dict({"type": "exact", "std": 1e-6}, where="sensor")
    with pytest.raises(ValueError, match=r"solver = 'Bogus' is not allowed: allowed "
                                         r"HarmonicBalance, IMEX, PeriodicIMEX, a diffrax"):
        _config.from_name("Bogus", bj.AbstractSteadyStateSolver, what="solver")
    with pytest.raises(TypeError, match="object is not a configuration class: allowed "
                                        "CosineBreathing, Crack, "):
        _config.to_dict(object())


def test_results_file_attributes_of_the_earlier_layout_still_load():
    """The attributes as `disk_attributes` and `SolveOptions.attributes` wrote them before
    this module (main at b4d3954), read back as numpy scalars; an attribute of no field is
    ignored, as those readers did."""
    attrs = {"disk.n_blades": np.int64(6), "disk.rpm": np.float64(4000.0),
             "disk.spin_softening": np.int64(1), "disk.crack_base": "static",
             "disk.shroud_law": "MemorylessFriction",
             "disk.shroud_law.sharpness": np.float64(40.0),
             "disk.shroud_law.slip_velocity": np.float64(1e-3),
             "disk.breathing_law": "CosineBreathing", "disk.no_such_field": np.float64(1.0),
             "options.transient_periods": np.int64(7), "options.window_periods": np.int64(2),
             "options.samples_per_period": np.int64(32), "options.solver": "HarmonicBalance",
             "options.rtol": np.float64(1e-6), "options.atol": np.float64(1e-9),
             "options.max_steps": np.int64(1000), "options.solver.harmonics": np.int64(7),
             "options.solver.continuation": "5.0,2.0",
             "options.solver.truncation_check": np.int64(0)}
    disk = _netcdf.config_from_attributes(attrs, "disk", bj.Disk)
    assert disk == bj.Disk(n_blades=6, rpm=4000.0, spin_softening=True, crack_base="static",
                           shroud_law=bj.MemorylessFriction(sharpness=40.0))
    options = _netcdf.config_from_attributes(attrs, "options", bj.SolveOptions)
    assert options == bj.SolveOptions(7, 2, 32, bj.HarmonicBalance(
        harmonics=7, continuation=(5.0, 2.0), truncation_check=False), 1e-6, 1e-9, 1000)
    # a diffrax solver was written by its class name alone, and still is
    dopri = {"options.solver": "Dopri8"}
    assert _netcdf.config_from_attributes(dopri, "options", bj.SolveOptions) == bj.SolveOptions(
        solver=diffrax.Dopri8())
    assert _netcdf.config_attributes(bj.SolveOptions(solver=diffrax.Dopri8()), "options")[
        "options.solver"] == "Dopri8"
