"""One case, solved as a sweep solves it: `simulate`.

A case goes through the batch engine (`_batch.solve_case`): the chunk program of `run_cases`,
on the same devices, with the window kept. So a case alone gives, to the last bit, what it
gives inside a sweep or a Monte Carlo study on as many devices.
"""

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from ._batch import MIN_WIDTH, solve_case
from ._devices import resolve_devices
from ._run import LocalDevices, refuses_removed_keywords
from .._model._disk import Crack, Disk, one_case
from ._solve import Result, SolveOptions, check_memory, solve_options, zero_state
from .._validate import instance, real


@refuses_removed_keywords
def simulate(disk: Disk, crack: Crack | None = None, *, seed: int = 0,
             y0: Float[Array, "5 blades"] | None = None, options: SolveOptions | None = None,
             executor: LocalDevices | None = None, **solve) -> Result:
    """Simulate one disk to steady state and extract its features (MODEL.md §6–7).

    **Arguments:**

    - `disk`: the Disk; `crack`: a Crack or None for an intact disk.
    - `seed`: integer seed in [0, 2**63) of the stiffness mistuning (MODEL.md §2).
    - `y0`: initial state, a real array (5, N) — rows x_t, x_b (m), v_t, v_b (m/s), w (m);
      rest if None.
    - `options`: a `SolveOptions` (None: the defaults), or its fields as keyword shortcuts
      (`transient_periods=…`, `solver=…`, `rtol=…`, …), not both.
    - `executor`: the local devices the case is split over, `LocalDevices(n)` (None:
      `LocalDevices()`, every local device). The case is solved by the program a sweep on as
      many devices uses, so it equals the same case in such a sweep bit for bit; on another
      device count it agrees to the solver's tolerance. (One case has no chunks to hand to
      Dask workers: a `DaskExecutor` is refused.)

    **Returns:** a `Result`. A failed solve is reported in `Result.status`, not raised.

    **Raises** TypeError/ValueError for bad input (and for sizes that cannot fit in this
    machine's memory), RuntimeError if jax is in float32 (`jax_enable_x64` off).
    """
    one_case("simulate", disk, crack, seed)
    options = solve_options(options, solve)
    executor = LocalDevices() if executor is None else instance(
        "executor", executor, LocalDevices, "None or a bladejax.LocalDevices(n) (one case "
        "runs in this process)")
    devices = resolve_devices(executor.devices)
    # Before the state at rest or any window is made: the chunk solved (MIN_WIDTH copies of
    # the case on each device) and the Result's window.
    check_memory("simulate", disk.n_blades, options, width=MIN_WIDTH * len(devices), windows=1)
    if y0 is not None:
        real("y0", y0, "m, m/s", arrays=True)
        y0 = np.asarray(y0, dtype=float)
        if y0.shape != zero_state(disk).shape:
            raise ValueError(f"y0 has shape {y0.shape}; allowed (5, {disk.n_blades}).")
    # No crack is depth 0, the intact blade exactly: a sweep's uncracked reference.
    depth, location, blade = ((0.0, 0.0, 0) if crack is None
                              else (crack.depth, crack.location, crack.blade))
    features, ys = solve_case(disk, float(depth), float(location), int(seed), int(blade), y0,
                              options, devices)
    dtype = jnp.result_type(float)
    features = jax.tree.map(jnp.asarray, features)
    ys = jnp.asarray(ys, dtype)
    return Result(time=jnp.asarray(options.window_times(float(disk.period)), dtype),
                  blade_displacement=ys[:, 1], tenon_displacement=ys[:, 0], features=features,
                  disk=disk, crack=crack, seed=int(seed), options=options)
