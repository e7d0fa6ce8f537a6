"""The explicit right-hand side f_E alone, batch axis major or minor (issue 25, point 3).

`jax.vmap(bladejax.explicit_rhs)` over B cases of the standard crack (seeds 0…B−1), called
2000 times in a `lax.fori_loop` whose state is the batch of states (so nothing is hoisted out of
the loop), with the batch as the leading axis of the state, (B, 5, N) (what `jax.vmap` of the
solve gives: diffrax's batched while loop carries the batch first), or as the last, (5, N, B),
where the blades of one row of all cases are contiguous. Process CPU time (not wall: the
machine is shared), minimum of 5 runs, per evaluation and per case.

    PYTHONPATH=src python benchmarks/fe_layout.py --batch-sizes 64,256
"""

import argparse
import time

import jax

jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import bladejax  # noqa: E402
from bladejax._model._dynamics import _assemble  # noqa: E402

CALLS = 2000


def timed(batch, minor):
    disk = bladejax.Disk()
    crack = bladejax.Crack(blade=0, depth=1.3e-3, location=0.065)
    systems = jax.vmap(lambda s: _assemble(disk, crack, s))(jnp.arange(batch))
    rng = np.random.default_rng(0)
    scale = np.array([1e-5, 1e-4, 1e-2, 1e-1, 1e-5])[None, :, None]
    y0 = jnp.asarray(rng.normal(size=(batch, 5, disk.n_blades)) * scale)
    t0 = jnp.asarray(rng.uniform(0.0, 0.01, size=batch))
    axis = 2 if minor else 0
    rhs = jax.vmap(bladejax.explicit_rhs, in_axes=(0, axis, 0), out_axes=axis)

    @jax.jit
    def run(y, t, s):
        return jax.lax.fori_loop(0, CALLS, lambda i, y: y + 1e-9 * rhs(t + i * 1e-6, y, s), y)

    y = jnp.transpose(y0, (1, 2, 0)) if minor else y0
    jax.block_until_ready(run(y, t0, systems))
    best = np.inf
    for _ in range(5):
        start = time.process_time()
        jax.block_until_ready(run(y, t0, systems))
        best = min(best, time.process_time() - start)
    return best / CALLS


def main():
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--batch-sizes", default="64,256")
    args = p.parse_args()
    print(f"bladejax from {bladejax.__file__}")
    for batch in map(int, args.batch_sizes.split(",")):
        major, minor = timed(batch, False), timed(batch, True)
        print(f"B={batch:4d}  batch major (B, 5, N): {major * 1e6:7.2f} µs/eval "
              f"{major / batch * 1e9:6.0f} ns/case   batch minor (5, N, B): {minor * 1e6:7.2f} "
              f"µs/eval {minor / batch * 1e9:6.0f} ns/case   major/minor {major / minor:.2f}",
              flush=True)


if __name__ == "__main__":
    main()
