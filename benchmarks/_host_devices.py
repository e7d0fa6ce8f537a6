"""Expose CPU cores as JAX host devices: must run before jax starts its CPU backend."""

import os


def expose(n: int) -> None:
    """Append `--xla_force_host_platform_device_count=n` to XLA_FLAGS (nothing if n ≤ 1)."""
    if n > 1:
        os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "")
                                   + f" --xla_force_host_platform_device_count={n}")
