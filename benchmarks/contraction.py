"""The certificate's contraction ρ̂ (`PeriodicIMEX`) against the period map's true spectral
radius: the eigenvalues of the monodromy matrix ∂Φ/∂y, by central differences in the 5N
state directions (each row's step 1e-5 of its size) of one period of the IMEX integration at
rtol 1e-10 from the certified orbit, the 10N integrations vmapped.

    python benchmarks/contraction.py [--random 0,1,2] [--standard]
"""

import argparse
import os
import sys

import jax
import jax.numpy as jnp
import numpy as np

jax.config.update("jax_enable_x64", True)
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import bladejax as bj  # noqa: E402
import _steady_cases as C  # noqa: E402
from bladejax._solvers._integrators import integrate_stats  # noqa: E402


def monodromy_radius(system, y, period):
    def flow(y0):
        return integrate_stats(system, y0, 0.0, period, jnp.zeros(1), rtol=1e-10, atol=1e-13,
                               max_steps=5_000_000).y_final

    y = np.asarray(y)
    size = np.maximum(np.max(np.abs(y), axis=1, keepdims=True), 1e-12)
    size[4] = max(size[4, 0], size[1, 0])
    eps = (1e-5 * np.broadcast_to(size, y.shape)).ravel()
    steps = np.diag(eps).reshape(-1, *y.shape)
    starts = jnp.asarray(np.concatenate([y + steps, y - steps]))
    ends = np.asarray(jax.jit(jax.vmap(flow))(starts)).reshape(2, y.size, y.size)
    # column j: dΦ/dy_j, in the scaled coordinates (each row by its size)
    jac = ((ends[0] - ends[1]) / (2 * eps[:, None])).T
    scale = np.broadcast_to(size, y.shape).ravel()
    jac = jac / scale[:, None] * scale[None, :]
    return float(np.max(np.abs(np.linalg.eigvals(jac))))


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--random", default="0,1,2")
    parser.add_argument("--standard", action="store_true")
    args = parser.parse_args()
    draws = C.random_draws()
    cases = [(f"random {i}", draws[int(i)]) for i in args.random.split(",") if i]
    if args.standard:
        cases.insert(0, ("standard", dict(disk={}, crack=(0, 1.3e-3, 0.065), seed=0)))
    solver = bj.PeriodicIMEX()
    options = bj.SolveOptions(solver=solver)
    for label, case in cases:
        disk = bj.Disk(**case["disk"])
        blade, depth, location = case["crack"]
        system = bj.assemble(disk, bj.Crack(blade=blade, depth=depth, location=location),
                             case["seed"])
        out = jax.jit(lambda s, y: solver.orbit(s, y, float(disk.period), options))(
            system, jnp.zeros((5, disk.n_blades)))
        rho_true = monodromy_radius(system, out[1], float(disk.period))
        print(f"{label:10s} status {int(out[2])} steps {int(out[3])} residual {float(out[4]):.2e}"
              f"  rho_hat {float(out[5]):.3f}  monodromy spectral radius {rho_true:.3f}",
              flush=True)


if __name__ == "__main__":
    main()
