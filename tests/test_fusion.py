"""The IMEX step as XLA compiles it (issue 25): the forces that several entries of f_E read (cos
ωt and sin ωt of a case, the gap force between two tenons) are computed once, not in the fusion
that writes f_E's rows, which evaluates each of its entries on its own; the ops of f_E and of
one IMEX step are pinned at their measured counts."""

import re

import diffrax as dfx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import bladejax
from bladejax._model._dynamics import _assemble, explicit_rhs, implicit_rhs
from bladejax._solvers._integrators import FrictionKenCarp4

TRANSCENDENTAL = ("cosine", "sine", "exponential", "log-plus-one", "log", "tanh", "power")


def _entry_thunks(text):
    """Opcodes of the entry computation's instructions that run as a thunk (all but the free
    ones: parameter, get-tuple-element, tuple, constant, bitcast)."""
    entry = re.search(r"^ENTRY .*?^\}", text, re.M | re.S).group(0)
    ops = re.findall(r"^\s+(?:ROOT )?%[\w.\-]+ = (?:\(.*?\)|\S+) ([a-z][a-z\-]*)\(", entry,
                     re.M)
    return [op for op in ops
            if op not in ("parameter", "get-tuple-element", "tuple", "constant", "bitcast")]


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
    # Five ops per evaluation that depend on the state and time: cos/sin (one stacked array;
    # in the IMEX step one per step for all stages), the roll of x_b, the softplus, the gap dot,
    # the rows (2026-12-19: six, cos/sin as a stack and a dot; benchmarks/LOG.md, issue 25).
    # One system, closed over: its own divisions fold away.
    system = _assemble(disk, crack, 0)
    one = jax.jit(jax.vmap(lambda t, y: bladejax.explicit_rhs(t, y, system)))
    thunks = _entry_thunks(one.lower(t, y).compile().as_text())
    assert thunks == ["fusion"] * 5, thunks


def _step_program(batch):
    """The optimised HLO of one `FrictionKenCarp4.step` of the default solve (default laws and
    tolerances, 3 Newton iterations), vmapped over `batch` cases; the systems, the states and
    the first-same-as-last stage are inputs, so only the step is compiled."""
    disk = bladejax.Disk()
    crack = bladejax.Crack(blade=0, depth=1.3e-3, location=0.065)
    systems = jax.vmap(lambda s: _assemble(disk, crack, s))(jnp.arange(batch))
    terms = dfx.MultiTerm(dfx.ODETerm(explicit_rhs), dfx.ODETerm(implicit_rhs))
    solver = FrictionKenCarp4(3e-4, 3e-7)
    y0 = jnp.asarray(np.random.default_rng(0).normal(size=(batch, 5, disk.n_blades)) * 1e-5)
    t0 = jnp.linspace(0.0, 1e-3, batch)
    state = jax.vmap(lambda t, y, s: solver.init(terms, t, t + 1e-6, y, s))(t0, y0, systems)

    def step(t, y, s, fsal):
        return solver.step(terms, t, t + 1e-6, y, s, fsal, False)[:4]

    return jax.jit(jax.vmap(step)).lower(t0, y0, systems, state).compile().as_text()


@pytest.mark.slow  # compiles the whole step: 16–19 s at load 7; the parts above are pinned cheaply
def test_imex_step_thunks():
    # Measured 2026-12-20 (jax 0.10.2, CPU) on this program at batch 2–3: 125 thunks before
    # issue 25's second pass, 110 after (61 with the stacked Newton and gap forces, which cost
    # more CPU time and were not kept: benchmarks/LOG.md); 112 since the laws' values
    # (slip velocity, gap smoothing) are inputs of the compiled solve instead of constants
    # folded into it (two fusions more, measured on both trees: 110 at de54a8d, 112 after).
    thunks = _entry_thunks(_step_program(3))
    assert len(thunks) <= 112, (len(thunks), sorted(set(thunks)))
