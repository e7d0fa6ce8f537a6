"""XLA operations per step of the library's default solve, counted two ways (issue 25, point 2).

The program is the one `bladejax.run_cases` runs per chunk: `jax.vmap` over B cases of
`IMEX().steady_window` (default laws and tolerances; 1 + 1 periods at 64 samples per period,
standard crack, seeds 0…B−1), compiled for one CPU device.

1. **Static**: the optimised HLO (`jax.jit(f).lower(...).compile().as_text()`) of the step loop
   (diffrax's outer `while`): the instructions of its body and condition that run as a thunk
   (every instruction but parameter, get-tuple-element, tuple, constant and bitcast, which
   are free), and the same for each loop nested in the body (the save-point loop; until
   2026-12-20 also the two `step_ts` searches of diffrax's clipping controller), with their
   counts per iteration. A step runs
   the body, its condition, and each nested loop's condition at least once.
2. **Dynamic** (`--profile`): a `jax.profiler` trace of one solve (perfetto JSON export). Each
   thunk the XLA CPU runtime runs is one event named after its HLO instruction (only those
   names are counted; the trace also holds an "end: …" event per thunk, and the runtime's and
   Python's own spans). Per attempted step = thunks / the number of times the step loop's
   condition ran. The trace keeps at most 1,000,000 events, so it ends where they run out:
   after about 2,900 of the solve's ~6,100 steps at 170 thunks per step (all in the
   transient), about 5,000 at 96 (into the window, whose steps also run the save loop). To
   compare two trees over the same steps, `--steps K` counts the first K only. It also sums the thunks' time per kind (the instruction's name
   without its number, e.g. `multiply_tanh_fusion`), leaving out the loops' own spans, which
   hold their ops'.
3. **By what it computes** (both counts): each thunk is attributed to the code that produced
   its HLO instruction (for a fusion, its root's), read from the module's stack frames: the
   innermost frame in bladejax or diffrax decides (`GROUPS`). Copies XLA inserts for the loop's
   carried state have no frame ("loop-carried copies").

`--time RUNS` also times the same program untraced (process CPU time, least of RUNS).

Run it on each tree to compare (the count is of the code on PYTHONPATH):

    PYTHONPATH=src python benchmarks/ops_per_step.py --batch 64 --profile --time 3
    PYTHONPATH=/path/to/other/tree/src python benchmarks/ops_per_step.py --profile
"""

import argparse
import collections
import glob
import gzip
import json
import re
import tempfile
import time

import jax

jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402

import bladejax  # noqa: E402
from bladejax._model._dynamics import _assemble  # noqa: E402
from bladejax._engine._solve import SolveOptions  # noqa: E402

FREE = {"parameter", "get-tuple-element", "tuple", "constant", "bitcast"}

LAWS = ("bladejax/_contact.py", "bladejax/_breathing.py")
# (group, file, function name prefix or None): the innermost frame of an instruction that meets
# a rule names its group (the contact laws have none: the Newton and f_E both call them).
GROUPS = (
    ("friction Newton", "bladejax/_integrators.py", "_newton_"),
    ("error norm (_rms)", "bladejax/_integrators.py", "_rms"),
    ("f_E (explicit_rhs)", "bladejax/_dynamics.py", "explicit_rhs"),
    ("f_E (explicit_rhs)", "bladejax/_dynamics.py", "forces"),
    ("f_E (explicit_rhs)", "bladejax/_dynamics.py", "_shared"),
    ("f_E (explicit_rhs)", "bladejax/_dynamics.py", "excitation"),
    ("f_E (explicit_rhs)", "bladejax/_dynamics.py", "_slider_rate"),
    ("f_E (explicit_rhs)", "bladejax/_dynamics.py", "shroud_kinematics"),
    ("f_I at the step's end (implicit_rhs)", "bladejax/_dynamics.py", "implicit_rhs"),
    ("step controller", "bladejax/_integrators.py", "_TwoTolerances"),
    ("stages, sums, Newton test (FrictionKenCarp4.step)", "bladejax/_integrators.py",
     "FrictionKenCarp4"),
    ("stages, sums, Newton test (FrictionKenCarp4.step)", "bladejax/_integrators.py",
     "_add_rows"),
    ("step controller", "diffrax/_step_size_controller/", None),
    ("dense output and save points", "diffrax/_local_interpolation.py", None),
    ("dense output and save points", "diffrax/_integrate.py",
     "loop.<locals>.body_fun_aux.<locals>.save_ts"),
    ("diffrax loop bookkeeping", "diffrax/", None),
    ("other bladejax", "bladejax/", None),
)


def program(batch, transient_periods=1, window_periods=1, samples=64):
    disk = bladejax.Disk()
    crack = bladejax.Crack(blade=0, depth=1.3e-3, location=0.065)
    opts = SolveOptions(transient_periods=transient_periods, window_periods=window_periods,
                        samples_per_period=samples)

    ts = opts.window_times(float(disk.period))

    def run(seeds):
        def one(seed):  # what solve_window runs, with the attempted steps too
            system = _assemble(disk, crack, seed)
            return opts.solver.steady_window(system, jnp.zeros((5, disk.n_blades)), ts,
                                             rtol=opts.rtol, atol=opts.atol,
                                             max_steps=opts.max_steps)
        return jax.vmap(one)(seeds)

    return jax.jit(run), jnp.arange(batch)


def computations(text):
    """{name: [instruction lines]} of an optimised HLO module's text."""
    comps, current = {}, None
    for line in text.splitlines():
        head = re.match(r"^(?:ENTRY )?%([\w.\-]+) ", line)
        if head and line.rstrip().endswith("{"):
            current = head.group(1)
            comps[current] = []
        elif line.startswith("}"):
            current = None
        elif current and re.match(r"\s+(ROOT )?%", line):
            comps[current].append(line.strip())
    return comps


def _frame_tables(text):
    """(files, functions, locations, frames) of an optimised HLO module's stack-frame tables."""
    section, tables = None, {"FileNames": {}, "FunctionNames": {}, "FileLocations": {},
                             "StackFrames": {}}
    for line in text.splitlines():
        if line in tables:
            section = line
            continue
        m = re.match(r"^(\d+) (.*)$", line)
        if section is None or not m:
            section = None if line and not m else section
            continue
        key, rest = int(m.group(1)), m.group(2)
        if section in ("FileNames", "FunctionNames"):
            tables[section][key] = rest.strip('"')
        else:
            tables[section][key] = {k: int(v) for k, v in re.findall(r"(\w+)=(\d+)", rest)}
    return (tables["FileNames"], tables["FunctionNames"], tables["FileLocations"],
            tables["StackFrames"])


def groups_of(text):
    """{instruction name: group} for every instruction of the module (`GROUPS`)."""
    files, funcs, locs, frames = _frame_tables(text)

    def group(frame):
        seen = set()
        while frame in frames and frame not in seen:  # innermost first; parents are id − 1
            seen.add(frame)
            loc = locs[frames[frame]["file_location_id"]]
            file, func = files[loc["file_name_id"]], funcs.get(loc["function_name_id"], "")
            for name, suffix, prefix in GROUPS:
                if suffix in file and not file.endswith(LAWS) and (prefix is None or func.startswith(prefix)):
                    return name
            frame = frames[frame]["parent_frame_id"] - 1
        return "unattributed"

    out = {}
    for lines in computations(text).values():
        for line in lines:
            name = re.match(r"(?:ROOT )?%([\w.\-]+)", line).group(1)
            sf = re.search(r"stack_frame_id=(\d+)", line)
            out[name] = group(int(sf.group(1))) if sf else (
                "loop-carried copies" if opcode(line) == "copy" else "unattributed")
    return out


def opcode(line):
    m = re.match(r"(?:ROOT )?%[\w.\-]+ = (?:\(.*?\)|\S+) ([a-z][a-z\-]*)\(", line)
    return m.group(1) if m else "?"


def thunks(lines):
    return collections.Counter(op for op in map(opcode, lines) if op not in FREE)


def step_loop(text):
    """(body, condition, [(name, body, condition)] of nested loops) of the step loop: the
    outermost `while` whose body holds other loops (diffrax's `outer-loop`)."""
    comps = computations(text)
    loops = [(re.search(r"condition=%([\w.\-]+)", l).group(1),
              re.search(r"body=%([\w.\-]+)", l).group(1), l)
             for lines in comps.values() for l in lines if opcode(l) == "while"]
    for cond, body, line in loops:
        if "outer-loop" in line and "while/body" not in line:
            nested = [(re.search(r"metadata=\{op_name=\"([^\"]+)", l).group(1).split("/")[-2]
                       if "op_name" in l else "?",
                       re.search(r"body=%([\w.\-]+)", l).group(1),
                       re.search(r"condition=%([\w.\-]+)", l).group(1))
                      for l in comps[body] if opcode(l) == "while"]
            return comps, body, cond, nested
    raise RuntimeError("no step loop found in the optimised HLO")


def static_count(text):
    comps, body, cond, nested = step_loop(text)
    b, c = thunks(comps[body]), thunks(comps[cond])
    base = sum(b.values()) - b["while"] + sum(c.values())
    print(f"static: step-loop body {sum(b.values()) - b['while']} thunks + condition "
          f"{sum(c.values())} = {base} per step before nested loops")
    print("        body by opcode:", dict(b.most_common()))
    least = base
    for name, nb, nc in nested:
        nbody, ncond = sum(thunks(comps[nb]).values()), sum(thunks(comps[nc]).values())
        least += ncond
        print(f"        nested loop ({name}): condition {ncond}, body {nbody} per iteration")
    print(f"        at least {least} per step (each nested condition once, no iteration)")
    group = groups_of(text)
    by = collections.Counter(group[re.match(r"(?:ROOT )?%([\w.\-]+)", l).group(1)]
                             for l in comps[body] + comps[cond]
                             if opcode(l) not in FREE | {"while"})
    print("        body + condition by what it computes:")
    for name, n in by.most_common():
        print(f"        {n:5d}  {name}")
    return comps, body, cond, nested


def main():
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--batch", type=int, default=8, help="cases (lanes) of the program")
    p.add_argument("--profile", action="store_true", help="also count thunks in a trace")
    p.add_argument("--steps", type=int, default=0, metavar="K",
                   help="count the trace's thunks over its first K attempted steps only (the "
                        "same steps for two trees: the trace's cap cuts a tree of fewer ops per "
                        "step later in the solve); default all the trace holds")
    p.add_argument("--time", type=int, default=0, metavar="RUNS",
                   help="also time RUNS untraced solves (process CPU time: the machine is "
                        "shared) and print the least, per accepted case-step")
    args = p.parse_args()
    print(f"bladejax from {bladejax.__file__}; jax {jax.__version__}")
    f, seeds = program(args.batch)
    start = time.perf_counter()
    compiled = f.lower(seeds).compile()
    print(f"compiled B={args.batch} in {time.perf_counter() - start:.1f} s")
    static_count(compiled.as_text())
    if args.time:
        out = jax.block_until_ready(compiled(seeds))
        best = min(cpu_time(compiled, seeds) for _ in range(args.time))
        steps = float(jnp.mean(out[2]))
        print(f"time: B={args.batch}, {steps:.0f} accepted steps per case, least of {args.time} "
              f"runs {best:.3f} s CPU, {best / args.batch / steps * 1e6:.2f} µs CPU per "
              f"accepted case-step")
    if args.profile:
        profile(compiled, seeds, args.steps)


def cpu_time(f, seeds):
    start = time.process_time()
    jax.block_until_ready(f(seeds))
    return time.process_time() - start


def profile(f, seeds, steps=0):
    """Thunks per step of a traced solve: every thunk event over the number of times the step
    loop's condition ran (its thunks' names from the optimised HLO: once per iteration, plus
    one), so a trace cut at the event cap still gives the rate."""
    batch = seeds.shape[0]
    comps, body, cond, nested = step_loop(f.as_text())
    cond_names = [re.match(r"(?:ROOT )?%([\w.\-]+)", l).group(1) for l in comps[cond]
                  if opcode(l) not in FREE]
    out = jax.block_until_ready(f(seeds))
    with tempfile.TemporaryDirectory() as tmp:
        jax.profiler.start_trace(tmp, create_perfetto_trace=True)
        start = time.perf_counter()
        out = jax.block_until_ready(f(seeds))
        wall = time.perf_counter() - start
        jax.profiler.stop_trace()
        path = glob.glob(tmp + "/**/*perfetto_trace.json.gz", recursive=True)[0]
        events = json.load(gzip.open(path))
    events = events["traceEvents"] if isinstance(events, dict) else events
    # A thunk's event carries its HLO instruction's name; everything else (the runtime's own
    # spans, the Python frames, the thread pool's) is not counted.
    instructions = {re.match(r"(?:ROOT )?%([\w.\-]+)", l).group(1)
                    for lines in comps.values() for l in lines}
    ops = [e for e in events if e.get("ph") == "X" and "dur" in e
           and e.get("name") in instructions]
    names = collections.Counter(e["name"] for e in ops)
    if steps:  # the thunks before the condition's (steps + 1)-th run: `steps` whole steps
        cond = max(cond_names, key=lambda n: names[n])
        starts = sorted(float(e["ts"]) for e in ops if e["name"] == cond)
        if len(starts) <= steps:
            raise SystemExit(f"the trace holds only {len(starts) - 1} steps, not {steps}")
        ops = [e for e in ops if float(e["ts"]) < starts[steps]]
        names = collections.Counter(e["name"] for e in ops)
    loops = max(names[n] for n in cond_names)
    print(f"dynamic: B={batch}, {int(out[3].max())} attempted steps (longest case), traced "
          f"in {wall:.1f} s; {len(events)} trace events (cap 1,000,000), {len(ops)} thunks, "
          f"step-loop condition ran {loops} times")
    print(f"         {len(ops) / loops:.1f} thunks per attempted step")
    kinds = collections.defaultdict(float)
    kind_of = {re.match(r"(?:ROOT )?%([\w.\-]+)", l).group(1): opcode(l)
               for lines in comps.values() for l in lines}
    for e in ops:  # a loop's or call's span holds its ops' spans: only theirs are summed
        if kind_of[e["name"]] not in ("while", "call", "conditional"):
            kinds[re.sub(r"(\.\d+)+$", "", e["name"])] += float(e["dur"])
    total = sum(kinds.values())
    print("         op time by kind (fusion name without its number):")
    for k, v in sorted(kinds.items(), key=lambda kv: -kv[1])[:10]:
        print(f"         {100 * v / total:5.1f} %  {k}")
    group = groups_of(f.as_text())
    count, spent = collections.Counter(), collections.defaultdict(float)
    for e in ops:
        if kind_of[e["name"]] not in ("while", "call", "conditional"):
            count[group[e["name"]]] += 1
            spent[group[e["name"]]] += float(e["dur"])
    print("         per attempted step, by what it computes (thunks, share of op time):")
    for name, n in count.most_common():
        print(f"         {n / loops:6.1f}  {100 * spent[name] / total:5.1f} %  {name}")


if __name__ == "__main__":
    main()
