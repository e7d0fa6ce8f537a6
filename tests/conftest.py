"""Test configuration: the physics is checked in float64; compiled programs are shared.

The IMEX solve takes 10–20 s to compile on a 2-core CPU, and many tests (and the command-line
runs they start as subprocesses) compile the same programs, so the session shares one
persistent jax compilation cache: the per-user folder bladejax itself uses
(`platformdirs.user_cache_dir("bladejax")/jax`), so that a second run of the suite on a machine
compiles almost nothing (a cached program gives the same bits as a fresh compile; jax keys it by
the program, the jax version and the backend). `BLADEJAX_TEST_FRESH_CACHE=1` uses a new
temporary folder instead, to time a run on a fresh machine. `BLADEJAX_COMPILE_REPORT=<prefix>`
writes each test's XLA compiles (count, seconds, which program) for `tests/_compile_report.py`.
"""

import os
import tempfile

# One BLAS/LAPACK thread per test process, set before numpy, scipy and jaxlib load OpenBLAS:
# the suite runs two processes on two cores, and OpenBLAS's own threads (one per core in each
# process) spin against each other there; jax's CPU eig (the Hill matrix of
# test_response.py, 165 x 165) took 1.5 s instead of 0.08 s under that load.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
# equinox's runtime checks (`eqx.error_if`, in diffrax's solves and the library) as NaN results
# instead of host callbacks, read by equinox when it is imported (its documented
# `EQX_ON_ERROR`): a program with a host callback has a new persistent-cache key in every
# process, so each test that jits the library's internals or diffrax itself compiled again on
# every run (55 s of a warm run of six files). The chunk programs users run are traced in this
# mode anyway (`_exported._runtime_checks_as_nan`); test_measurement.py checks the raising
# default of a user's own jit.
os.environ.setdefault("EQX_ON_ERROR", "nan")

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
# One CPU device in this process, as before `import bladejax` exposed every core (_devices.py):
# the in-process tests compare sweeps with one-device solves to the last bits. Subprocesses
# (the command line) still get bladejax's default, every core.
jax.config.update("jax_num_cpu_devices", 1)

if os.environ.get("BLADEJAX_TEST_FRESH_CACHE", "").strip() not in ("", "0"):
    _CACHE = tempfile.mkdtemp(prefix="bladejax-test-jax-cache-")
else:
    import platformdirs

    _CACHE = os.path.join(platformdirs.user_cache_dir("bladejax"), "jax")
    os.makedirs(_CACHE, exist_ok=True)
os.environ["JAX_COMPILATION_CACHE_DIR"] = _CACHE  # for the subprocesses
os.environ["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"] = "0"
os.environ["JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES"] = "0"
jax.config.update("jax_compilation_cache_dir", _CACHE)
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0)
jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)

import collections

import pytest

_INVALID_INPUTS = collections.Counter()


@pytest.fixture(scope="session")
def invalid_inputs():
    """Counter of the invalid inputs the property-based tests tried, by group
    (tests/test_input_types.py); the total is printed at the end of the run."""
    return _INVALID_INPUTS


@pytest.fixture
def solves(monkeypatch):
    """The number of chunks actually solved (not loaded from a checkpoint) since the test
    began: `solves["n"]`."""
    from bladejax._engine import _batch
    from helpers import count_calls

    return count_calls(monkeypatch, _batch, "_chunk_features")


_REPORT = None
if os.environ.get("BLADEJAX_COMPILE_REPORT"):
    from _compile_report import CompileReport

    _REPORT = CompileReport(os.environ["BLADEJAX_COMPILE_REPORT"])
    _REPORT.install()


@pytest.hookimpl(tryfirst=True)
def pytest_runtest_protocol(item):
    if _REPORT is not None:
        _REPORT.test = item.nodeid


#: The test files by their cold wall time, longest first (measured with BLADEJAX_COMPILE_REPORT,
#: see tests/_compile_report.py); files not listed follow in their usual order. The two test
#: processes take whole files in this order as each finishes one (`--dist loadfile` with
#: `--no-loadscope-reorder`; xdist's default would queue the files with the most tests first,
#: leaving a long file of three tests for the end), so the longest files start first and the
#: two processes finish together instead of one waiting for the other's last long file.
LONGEST_FIRST = (
    "test_response.py", "test_periodic.py", "test_solver_output.py", "test_sweep.py",
    "test_regularisation.py", "test_identify.py", "test_montecarlo.py", "test_cli.py",
    "test_harmonic.py", "test_faults.py", "test_dynamics.py", "test_default_path.py",
    "test_integrators.py", "test_executor.py", "test_exported.py", "test_reproduction.py",
    "test_devices.py", "test_contact.py", "test_end_to_end.py", "test_measurement.py",
    "test_docs.py", "test_input_types.py", "test_presentation.py", "test_validation.py",
    "test_features.py", "test_architecture.py", "test_fusion.py", "test_crack.py")


def pytest_collection_modifyitems(items):
    rank = {name: i for i, name in enumerate(LONGEST_FIRST)}
    # A stable sort: each file's tests keep their order.
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))


def pytest_runtest_logreport(report):
    if _REPORT is not None:
        _REPORT.wall[report.nodeid.split("::")[0]] += report.duration


def pytest_sessionfinish(session):
    if _REPORT is not None:
        _REPORT.write(os.environ.get("PYTEST_XDIST_WORKER", "main"))


def pytest_terminal_summary(terminalreporter):
    if _INVALID_INPUTS:
        groups = ", ".join(f"{g} {n}" for g, n in sorted(_INVALID_INPUTS.items()))
        terminalreporter.write_line(
            f"bladejax input checks: {sum(_INVALID_INPUTS.values())} invalid inputs tried "
            f"({groups}); a test fails if one is accepted or raises anything but a clear "
            "TypeError/ValueError.")
