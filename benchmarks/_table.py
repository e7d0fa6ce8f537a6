"""The results table shared by bench_cpu.py and gpu.py."""


def print_table(rows, baseline="numba"):
    """Markdown table: per case seconds, steps, µs per case-step, compile, accuracy, memory, and
    the ratios this/`baseline` and scipy/this (same batch size; scipy's per-case time is
    independent of the batch)."""
    print("\n| method | B | s/case | cases/s | steps/case | µs/case-step | compile s "
          f"| accuracy (worst) | MB/case | this/{baseline} | scipy RK45/this | scipy DOP853/this |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    by = {(r["method"], r["batch"]): r for r in rows}
    scipy = {m: next((r for r in rows if r["method"] == m), None) for m in ("rk45", "dop853")}
    f = lambda x: "" if x is None else f"{x:.3g}"  # noqa: E731
    for r in rows:
        b = r["batch"]
        base = by.get((baseline, b)) or next(
            (x for x in rows if x["method"] == baseline and x.get("per_case_independent")), None)
        rk, dp = by.get(("rk45", b)) or scipy["rk45"], by.get(("dop853", b)) or scipy["dop853"]
        print(f"| {r['method']} | {b} | {r['s_case']:.4g} | {1 / r['s_case']:.4g} | "
              f"{r['steps']:.0f} | {r['us_step']:.3g} | {r['compile']:.1f} | "
              f"{r['acc']} ({r['worst']:.2g}) | {r['mem'] / 1e6:.3g} | "
              f"{f(r['s_case'] / base['s_case']) if base else ''} | "
              f"{f(rk['s_case'] / r['s_case']) if rk else ''} | "
              f"{f(dp['s_case'] / r['s_case']) if dp else ''} |")
