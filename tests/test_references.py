"""The stored references of tests/data are what their solves give today (tests/_references.py).

Slow: each is a long tight solve (Dopri8 at rtol 1e-10 on the standard window, Tsit5's 610k
steps). A change of the model or of what `simulate` returns that moves them fails here; then
`python tests/_references.py NAME` writes the file anew, and the default-run tests that read it
check the library against the new numbers.
"""

import numpy as np
import pytest

from _references import REFERENCES, Stored


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(REFERENCES))
def test_stored_reference_is_what_its_solve_gives(name):
    fresh = REFERENCES[name]()
    stored = Stored(name)
    assert sorted(fresh) == sorted(vars(stored)), name
    for key, value in fresh.items():
        want = getattr(stored, key)
        assert np.shape(value) == np.shape(want), key
        # The same program on the same jax gives the same bits; another CPU or XLA version
        # may round differently, far below what the tests read from these files.
        scale = max(float(np.max(np.abs(want))), 1e-300)
        assert np.max(np.abs(np.asarray(value, float) - np.asarray(want, float))) <= 1e-9 * scale, key
