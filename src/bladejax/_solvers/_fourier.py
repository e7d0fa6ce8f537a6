"""Real Fourier series of T-periodic signals, as the harmonic balance uses them.

A signal of H harmonics is stored as K = 2H + 1 real coefficients on the last axis,
`[a_0, a_1 … a_H, b_1 … b_H]`, meaning x(θ) = a_0 + Σ_k a_k cos kθ + b_k sin kθ with θ = ωt.
Samples are taken at θ_j = 2πj/n, j = 0 … n − 1 (one period, right end excluded), on axis 0.

`synthesize` and `project` are the inverse and forward discrete transforms (exact inverses of one
another while H < n/2); `product_block` is the matrix of "multiply by a sampled function a(θ),
then project", built from the harmonics of a alone (no n × K matrices).
"""

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float


def n_coefficients(harmonics: int) -> int:
    return 2 * harmonics + 1


def harmonics_of(coefficients: Float[Array, "... K"]) -> int:
    return (coefficients.shape[-1] - 1) // 2


def synthesize(coefficients: Float[Array, "... K"], n: int) -> Float[Array, "n ..."]:
    """Samples of the series at θ_j = 2πj/n (axis 0), by one inverse real FFT."""
    h = harmonics_of(coefficients)
    if not h < n / 2:
        raise ValueError(f"{n} samples cannot carry {h} harmonics: allowed n > 2H = {2 * h}.")
    a0 = coefficients[..., :1]
    a = coefficients[..., 1:h + 1]
    b = coefficients[..., h + 1:]
    z = jnp.concatenate([a0, 0.5 * (a - 1j * b)], axis=-1) * n
    z = jnp.pad(z, [(0, 0)] * (z.ndim - 1) + [(0, n // 2 + 1 - (h + 1))])
    return jnp.moveaxis(jnp.fft.irfft(z, n=n, axis=-1), -1, 0)


def project(samples: Float[Array, "n ..."], harmonics: int) -> Float[Array, "... K"]:
    """Coefficients of the first `harmonics` harmonics of uniform samples (axis 0) over a period."""
    n = samples.shape[0]
    z = jnp.moveaxis(jnp.fft.rfft(samples, axis=0)[: harmonics + 1], 0, -1) / n
    return jnp.concatenate([z[..., :1].real, 2.0 * z[..., 1:].real, -2.0 * z[..., 1:].imag],
                           axis=-1)


def resize(coefficients: Float[Array, "... K"], harmonics: int) -> Float[Array, "... K2"]:
    """The same series with `harmonics` harmonics: truncated, or padded with zero harmonics."""
    h = harmonics_of(coefficients)
    m = min(h, harmonics)
    pad = [(0, 0)] * (coefficients.ndim - 1) + [(0, harmonics - m)]
    a = jnp.pad(coefficients[..., 1:m + 1], pad)
    b = jnp.pad(coefficients[..., h + 1:h + 1 + m], pad)
    return jnp.concatenate([coefficients[..., :1], a, b], axis=-1)


def amplitudes(coefficients: Float[Array, "... K"], n: int) -> Float[Array, "... n"]:
    """Single-sided amplitudes √(a_k² + b_k²) of harmonics 1 … n (zero beyond H), as the
    window's FFT gives them."""
    c = resize(coefficients, max(n, harmonics_of(coefficients)))
    h = harmonics_of(c)
    return jnp.hypot(c[..., 1:n + 1], c[..., h + 1:h + 1 + n])


def derivative(coefficients: Float[Array, "... K"], frequency) -> Float[Array, "... K"]:
    """Coefficients of dx/dt for x(ωt) (`frequency` ω in rad/s): a_k' = kω b_k, b_k' = −kω a_k."""
    h = harmonics_of(coefficients)
    k = jnp.arange(1, h + 1) * frequency
    a = coefficients[..., 1:h + 1]
    b = coefficients[..., h + 1:]
    return jnp.concatenate([jnp.zeros_like(coefficients[..., :1]), k * b, -k * a], axis=-1)


def derivative_matrix(harmonics: int, frequency) -> Array:
    """The K × K matrix D of `derivative` (dx/dt coefficients = D @ x coefficients)."""
    return derivative(jnp.eye(n_coefficients(harmonics)), frequency).T


def _product_tables(harmonics: int):
    """Index and weight tables of `product_block` (numpy, built at trace time)."""
    h = harmonics
    kk = np.concatenate([[0], np.arange(1, h + 1), np.arange(1, h + 1)])  # harmonic of basis p
    is_sin = np.concatenate([[False], np.zeros(h, bool), np.ones(h, bool)])
    weight = np.where(kk == 0, 1.0, 2.0)[:, None]  # projection onto a_0 is a mean, else 2×mean
    k, l = kk[:, None], kk[None, :]
    out_sin, in_sin = is_sin[:, None], is_sin[None, :]
    # Products to sums: cos k·cos l = ½[cos(k−l) + cos(k+l)], sin k·sin l = ½[cos(k−l) − cos(k+l)],
    # cos k·sin l = ½[sin(k+l) − sin(k−l)], sin k·cos l = ½[sin(k+l) + sin(k−l)].
    cc = ~out_sin & ~in_sin
    ss = out_sin & in_sin
    cs = ~out_sin & in_sin
    sc = out_sin & ~in_sin
    c_diff = 0.5 * weight * (cc | ss)
    c_sum = 0.5 * weight * (cc.astype(float) - ss)
    s_diff = 0.5 * weight * (sc.astype(float) - cs)
    s_sum = 0.5 * weight * (cs | sc)
    return (k - l + 2 * h, k + l + 2 * h), (c_diff, c_sum, s_diff, s_sum)


def product_block(samples: Float[Array, "n ..."], harmonics: int) -> Float[Array, "... K K"]:
    """The matrix B with B @ c = project(a · synthesize(c)) for the sampled function a (axis 0).

    Exact for the discrete transforms (needs 2H < n/2): with c_m = mean(a cos mθ) and
    s_m = mean(a sin mθ), each entry is a weighted c_{k∓l} or s_{k∓l}, so B costs one FFT of a
    and a gather, not n·K² multiplications.
    """
    n = samples.shape[0]
    h = harmonics
    if not 2 * h < n / 2:
        raise ValueError(f"{n} samples cannot carry products of {h} harmonics: allowed n > 4H.")
    z = jnp.moveaxis(jnp.fft.rfft(samples, axis=0)[: 2 * h + 1], 0, -1) / n
    c, s = z.real, -z.imag  # c_m, s_m for m = 0 … 2H
    c_ext = jnp.concatenate([c[..., :0:-1], c], axis=-1)  # m = −2H … 2H (c even, s odd)
    s_ext = jnp.concatenate([-s[..., :0:-1], s], axis=-1)
    (diff, add), (c_diff, c_sum, s_diff, s_sum) = _product_tables(h)
    return (c_diff * c_ext[..., diff] + c_sum * c_ext[..., add]
            + s_diff * s_ext[..., diff] + s_sum * s_ext[..., add])
