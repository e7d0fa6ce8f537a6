"""Test configuration: the physics is checked in float64; compiled programs are shared.

The IMEX solve takes 10–20 s to compile on a 2-core CPU, and many tests (and the command-line
runs they start as subprocesses) compile the same programs, so the session shares one
persistent jax compilation cache: the per-user folder bladejax itself uses
(`platformdirs.user_cache_dir("bladejax")/jax`), so that a second run of the suite on a machine
compiles almost nothing (a cached program gives the same bits as a fresh compile; jax keys it by
the program, the jax version and the backend). `BLADEJAX_TEST_FRESH_CACHE=1` uses a new
temporary folder instead, to time a run on a fresh machine.
"""

import os
import tempfile

import jax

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
    from bladejax import _batch
    from helpers import count_calls

    return count_calls(monkeypatch, _batch, "_chunk_features")


def pytest_terminal_summary(terminalreporter):
    if _INVALID_INPUTS:
        groups = ", ".join(f"{g} {n}" for g, n in sorted(_INVALID_INPUTS.items()))
        terminalreporter.write_line(
            f"bladejax input checks: {sum(_INVALID_INPUTS.values())} invalid inputs tried "
            f"({groups}); a test fails if one is accepted or raises anything but a clear "
            "TypeError/ValueError.")
