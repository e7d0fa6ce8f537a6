"""Linear solve of a cyclic block-tridiagonal system (the harmonic balance Jacobian of a disk).

Block row i (a blade) reads L_i x_{i−1} + D_i x_i + U_i x_{i+1} = r_i with cyclic neighbours.
Block Gaussian elimination along the chain 0 … N−2 with a "spike" column to the last block
(the corner), then the corner's own row: O(N·b³) work for blocks of size b, against O((N·b)³) for
a dense LU. Pivoting happens inside each diagonal block (partial pivoting); the blocks of a disk
are dominated by their diagonal (the blade's own stiffness and inertia), which is what makes the
block elimination stable here.

**No LAPACK.** The dense block solves are Gaussian elimination written in XLA's own operations
(`solve`), not `jax.lax.linalg.lu` / `jnp.linalg.solve` / `triangular_solve`: on the CPU those
are jaxlib's LAPACK custom calls, which split a batch (the vmapped cases of a chunk) over XLA's
intra-op thread pool (`jax::ParallelBatchMap`) and block until it is done. In a chunk split over
several CPU devices (`_batch.py`, one device per core) each device's program runs on a thread of
that same pool, one thread per core: when every pool thread is a device waiting inside such a
call, nobody is left to run the work they wait for, and the process hangs idle for ever
(jaxlib 0.10.2; the harmonic balance `run_cases` of 8 cases on 2 devices, benchmarks/LOG.md
2026-12-17 afternoon: both `tf_XLAEigen` threads in `ParallelBatchMap` under `lapack_dgetrf_ffi`
in the Newton while loop, 0 CPU seconds in minutes; tests/test_harmonic.py has the regression
test). XLA's own operations never wait on the pool, so the harmonic balance shares a program
over devices like the time integration does.
"""

import jax
import jax.numpy as jnp
from jaxtyping import Array, Float


def solve(a: Float[Array, "b b"], rhs: Float[Array, "b m"]) -> Float[Array, "b m"]:
    """X with a @ X = rhs: Gaussian elimination with partial pivoting (LAPACK's getrf + getrs
    algorithm), in XLA's own operations only (see the module docstring: no LAPACK custom call).
    Two loops of b steps: elimination of the augmented [a | rhs], then back substitution."""
    n = a.shape[-1]
    rows = jnp.arange(n)
    aug = jnp.concatenate([a, rhs], axis=1)

    def eliminate(k, aug):
        # The largest |entry| of column k on or below the diagonal becomes the pivot row.
        p = jnp.argmax(jnp.where(rows >= k, jnp.abs(aug[:, k]), -1.0))
        row_k, row_p = aug[k], aug[p]
        aug = aug.at[p].set(row_k).at[k].set(row_p)
        factors = jnp.where(rows > k, aug[:, k] / row_p[k], 0.0)
        return aug - factors[:, None] * row_p[None, :]

    aug = jax.lax.fori_loop(0, n, eliminate, aug)
    upper, y = aug[:, :n], aug[:, n:]

    def substitute(i, x):
        k = n - 1 - i
        # x's rows ≤ k are still 0, so the row's entries left of the diagonal (eliminated,
        # rounding-level) and its diagonal never enter the sum.
        return x.at[k].set((y[k] - upper[k] @ x) / upper[k, k])

    return jax.lax.fori_loop(0, n, substitute, jnp.zeros_like(y))


def inverse(a: Float[Array, "b b"]) -> Float[Array, "b b"]:
    """Inverse of a square matrix (`solve` with the identity)."""
    return solve(a, jnp.eye(a.shape[-1], dtype=a.dtype))


def cyclic_block_solve(lower: Float[Array, "N b b"], diag: Float[Array, "N b b"],
                       upper: Float[Array, "N b b"], rhs: Float[Array, "N b"]) -> Array:
    """Solve the cyclic block-tridiagonal system; returns x, shape (N, b).

    `lower[i]` multiplies x_{i−1} (x_{N−1} for i = 0), `upper[i]` multiplies x_{i+1} (x_0 for
    i = N−1). With N = 2 the two neighbours are the same block; pass its coupling once.
    """
    n, b = rhs.shape
    if n == 2:  # both neighbours of a block are the other block
        a = jnp.block([[diag[0], lower[0] + upper[0]], [lower[1] + upper[1], diag[1]]])
        return solve(a, rhs.reshape(-1, 1)).reshape(2, b)
    zero = jnp.zeros_like(diag[0])
    # Chain row i: l_i x_{i−1} + D_i x_i + u_i x_{i+1} + S_i x_corner = r_i (i = 0 … N−2).
    chain_lower = lower[: n - 1].at[0].set(zero)
    chain_upper = upper[: n - 1].at[n - 2].set(zero)
    spike = jnp.zeros_like(diag[: n - 1]).at[0].add(lower[0]).at[n - 2].add(upper[n - 2])
    # Corner row: Σ q_i x_i + D_{N−1} x_corner = r_{N−1}.
    corner_row = jnp.zeros_like(diag[: n - 1]).at[0].add(upper[n - 1]).at[n - 2].add(lower[n - 1])

    def eliminate(carry, row):
        d_prev, y_prev, q, z, rho = carry
        l_i, d_i, u_i, s_i, r_i, q_i = row
        # Y_{i−1} = D'_{i−1}⁻¹ [u | S | r] of the row before, already reduced.
        d_new = d_i - l_i @ y_prev[:, :b]
        s_new = s_i - l_i @ y_prev[:, b:2 * b]
        r_new = r_i - l_i @ y_prev[:, 2 * b]
        y = solve(d_new, jnp.concatenate([u_i, s_new, r_new[:, None]], axis=1))
        # The corner row loses x_i: its coefficient q (accumulated) times row i.
        q_full = q + q_i
        z = z - q_full @ y[:, b:2 * b]
        rho = rho - q_full @ y[:, 2 * b]
        q_next = -q_full @ y[:, :b]
        return (d_new, y, q_next, z, rho), y

    init_y = jnp.zeros((b, 2 * b + 1), rhs.dtype)
    init = (zero, init_y, jnp.zeros_like(zero), diag[n - 1], rhs[n - 1])
    rows = (chain_lower, diag[: n - 1], chain_upper, spike, rhs[: n - 1], corner_row)
    (_, _, _, z, rho), ys = jax.lax.scan(eliminate, init, rows)
    x_corner = solve(z, rho[:, None])[:, 0]

    def back(x_next, y):
        x = y[:, 2 * b] - y[:, :b] @ x_next - y[:, b:2 * b] @ x_corner
        return x, x

    _, xs = jax.lax.scan(back, jnp.zeros_like(x_corner), ys, reverse=True)
    return jnp.concatenate([xs, x_corner[None]], axis=0)
