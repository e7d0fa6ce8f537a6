"""The explicit right-hand side as XLA compiles it (issue 25): the forces that several entries
read (cos ωt and sin ωt of a case, the gap force between two tenons) are computed once, not in
the fusion that writes f_E's rows, which evaluates each of its entries on its own."""

import re

import jax
import jax.numpy as jnp
import numpy as np

import bladejax
from bladejax._dynamics import _assemble

TRANSCENDENTAL = ("cosine", "sine", "exponential", "log-plus-one", "log", "tanh", "power")


def _fused_computations(text):
    """{name: (root shape, opcodes)} of the fused computations of an optimised HLO module."""
    out, name, body = {}, None, []
    for line in text.splitlines():
        head = re.match(r"^%([\w.\-]+) \(.*\) -> (\S+) \{$", line)
        if head:
            name, shape, body = head.group(1), head.group(2), []
        elif line.startswith("}") and name:
            out[name] = (shape, body)
            name = None
        elif name:
            op = re.match(r"\s+(?:ROOT )?%[\w.\-]+ = \S+ ([a-z][a-z\-]*)\(", line)
            if op:
                body.append(op.group(1))
    return out


def test_explicit_rhs_rows_are_written_without_transcendentals():
    batch, disk = 8, bladejax.Disk()
    crack = bladejax.Crack(blade=0, depth=1.3e-3, location=0.065)
    systems = jax.vmap(lambda s: _assemble(disk, crack, s))(jnp.arange(batch))
    y = jnp.asarray(np.random.default_rng(0).normal(size=(batch, 5, disk.n_blades)) * 1e-5)
    t = jnp.linspace(0.0, 1e-3, batch)
    text = jax.jit(jax.vmap(bladejax.explicit_rhs)).lower(t, y, systems).compile().as_text()
    fusions = _fused_computations(text)
    rows = {f"f64[{batch},5,{disk.n_blades}]", f"f64[5,{batch},{disk.n_blades}]"}
    writers = {n: ops for n, (shape, ops) in fusions.items() if shape.split("{")[0] in rows}
    assert writers, "no fusion writes the rows of f_E"
    for name, ops in writers.items():
        assert not set(ops) & set(TRANSCENDENTAL), (name, sorted(set(ops) & set(TRANSCENDENTAL)))
    # ... and the gap's softplus and the excitation's cos/sin are still computed, once each.
    everywhere = [op for _, ops in fusions.values() for op in ops]
    assert everywhere.count("cosine") == 1 and everywhere.count("sine") == 1
    assert everywhere.count("log-plus-one") == 1
