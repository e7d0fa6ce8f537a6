"""Linear solve of a cyclic block-tridiagonal system (the harmonic balance Jacobian of a disk).

Block row i (a blade) reads L_i x_{i−1} + D_i x_i + U_i x_{i+1} = r_i with cyclic neighbours.
Block Gaussian elimination along the chain 0 … N−2 with a "spike" column to the last block
(the corner), then the corner's own row: O(N·b³) work for blocks of size b, against O((N·b)³) for
a dense LU. Pivoting happens inside each diagonal block (LU with partial pivoting); the blocks of
a disk are dominated by their diagonal (the blade's own stiffness and inertia), which is what
makes the block elimination stable here.
"""

import jax
import jax.numpy as jnp
from jaxtyping import Array, Float


def _lower_inverse(l: Array, unit_diagonal: bool) -> Array:
    """Inverse of a lower-triangular matrix by recursive 2 × 2 blocking (matrix products).

    XLA's CPU triangular solve with many right-hand sides is ~30× slower than LAPACK here; the
    blocked form spends its time in matrix products instead.
    """
    n = l.shape[-1]
    if n <= 8:
        eye = jnp.broadcast_to(jnp.eye(n, dtype=l.dtype), l.shape)
        return jax.lax.linalg.triangular_solve(l, eye, left_side=True, lower=True,
                                               unit_diagonal=unit_diagonal)
    k = n // 2
    a_inv = _lower_inverse(l[..., :k, :k], unit_diagonal)
    b_inv = _lower_inverse(l[..., k:, k:], unit_diagonal)
    top = jnp.concatenate([a_inv, jnp.zeros(l.shape[:-2] + (k, n - k), l.dtype)], axis=-1)
    bottom = jnp.concatenate([-b_inv @ l[..., k:, :k] @ a_inv, b_inv], axis=-1)
    return jnp.concatenate([top, bottom], axis=-2)


def inverse(a: Float[Array, "b b"]) -> Float[Array, "b b"]:
    """Inverse of a square matrix: LU with partial pivoting (LAPACK), then triangular inverses."""
    n = a.shape[-1]
    lu, _, perm = jax.lax.linalg.lu(a)
    l_inv = _lower_inverse(jnp.tril(lu, -1) + jnp.eye(n, dtype=a.dtype), True)
    u_inv = jnp.swapaxes(_lower_inverse(jnp.swapaxes(jnp.triu(lu), -1, -2), False), -1, -2)
    return (u_inv @ l_inv)[:, jnp.argsort(perm)]  # A = Pᵀ L U, so A⁻¹ = U⁻¹ L⁻¹ P


def cyclic_block_solve(lower: Float[Array, "N b b"], diag: Float[Array, "N b b"],
                       upper: Float[Array, "N b b"], rhs: Float[Array, "N b"]) -> Array:
    """Solve the cyclic block-tridiagonal system; returns x, shape (N, b).

    `lower[i]` multiplies x_{i−1} (x_{N−1} for i = 0), `upper[i]` multiplies x_{i+1} (x_0 for
    i = N−1). With N = 2 the two neighbours are the same block; pass its coupling once.
    """
    n, b = rhs.shape
    if n == 2:  # both neighbours of a block are the other block
        a = jnp.block([[diag[0], lower[0] + upper[0]], [lower[1] + upper[1], diag[1]]])
        return jnp.linalg.solve(a, rhs.reshape(-1)).reshape(2, b)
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
        y = inverse(d_new) @ jnp.concatenate([u_i, s_new, r_new[:, None]], axis=1)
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
    x_corner = jnp.linalg.solve(z, rho)

    def back(x_next, y):
        x = y[:, 2 * b] - y[:, :b] @ x_next - y[:, b:2 * b] @ x_corner
        return x, x

    _, xs = jax.lax.scan(back, jnp.zeros_like(x_corner), ys, reverse=True)
    return jnp.concatenate([xs, x_corner[None]], axis=0)
