"""Per-test XLA compile report, on only when `BLADEJAX_COMPILE_REPORT=<path prefix>` is set.

Almost all of the default run's time is XLA compiling, so this records, for every backend
compile in this process, the test it ran under (setup included: a module fixture's solve counts
against the first test that asked for it), the jitted function's name, the persistent-cache key
(which names the program: two tests with the same key share one compile) and whether the
persistent cache served it, plus jax's trace and lowering times, which no cache saves. Each
pytest process writes `<prefix>.<worker>.json`; summarise with
`python tests/_compile_report.py <prefix>`. Subprocesses (the command-line runs) are not counted.
"""

import collections
import json
import os
import sys
import threading

_EVENTS = {
    "/jax/core/compile/backend_compile_duration": "compile_s",
    "/jax/core/compile/jaxpr_trace_duration": "trace_s",
    "/jax/core/compile/jaxpr_to_mlir_module_duration": "lower_s",
}


class CompileReport:
    def __init__(self, prefix):
        self.prefix = prefix
        self.test = "<collection>"
        self.local = threading.local()
        self.compiles = []  # one dict per backend compile
        self.other = collections.defaultdict(lambda: collections.Counter())
        self.wall = collections.Counter()  # test file → seconds of setup, call and teardown

    def install(self):
        import jax
        from jax._src import compiler

        real_read = compiler._cache_read

        def reading(module_name, cache_key, *args, **kwargs):
            # The key is only known here; the duration event that follows picks it up.
            self.local.key = cache_key
            out = real_read(module_name, cache_key, *args, **kwargs)
            self.local.hit = out[0] is not None
            return out

        compiler._cache_read = reading
        jax.monitoring.register_event_duration_secs_listener(self.on_duration)

    def on_duration(self, event, secs, **kwargs):
        field = _EVENTS.get(event)
        if field is None:
            return
        if field == "compile_s":
            self.compiles.append(dict(
                test=self.test, fun=kwargs.get("fun_name", "?"), secs=secs,
                key=getattr(self.local, "key", None), hit=getattr(self.local, "hit", False)))
            self.local.key, self.local.hit = None, False
        else:
            self.other[self.test][field] += secs

    def write(self, worker):
        with open(f"{self.prefix}.{worker}.json", "w") as f:
            json.dump(dict(compiles=self.compiles, other=self.other, wall=self.wall), f)


def summarise(prefix, top=40):
    """Print compile seconds per file and per test, and the programs only one test uses."""
    import glob

    compiles, other = [], collections.defaultdict(collections.Counter)
    wall, worker_wall = collections.Counter(), {}
    paths = sorted(glob.glob(prefix + ".*.json"))
    if any(".gw" in p for p in paths):  # under xdist the controller only sees the workers' reports
        paths = [p for p in paths if ".gw" in p]
    for path in paths:
        data = json.load(open(path))
        compiles += data["compiles"]
        wall.update(data.get("wall", {}))
        worker_wall[path.rsplit(".", 2)[-2]] = sum(data.get("wall", {}).values())
        for t, c in data["other"].items():
            other[t].update(c)
    by_file = collections.defaultdict(lambda: [0, 0.0, 0.0])
    by_test = collections.defaultdict(lambda: [0, 0.0])
    users = collections.defaultdict(set)
    cost = collections.defaultdict(float)
    for c in compiles:
        f = c["test"].split("::")[0]
        by_file[f][0] += 1
        by_file[f][1] += c["secs"]
        by_test[c["test"]][0] += 1
        by_test[c["test"]][1] += c["secs"]
        users[c["key"]].add(c["test"])
        cost[c["key"]] = max(cost[c["key"]], c["secs"])
    for t, o in other.items():
        by_file[t.split("::")[0]][2] += o["trace_s"] + o["lower_s"]
    total = sum(c["secs"] for c in compiles)
    print(f"{len(compiles)} backend compiles, {total:.0f} s; {len(users)} distinct programs; "
          f"{sum(c['hit'] for c in compiles)} persistent-cache hits; trace+lower "
          f"{sum(v[2] for v in by_file.values()):.0f} s")
    print("wall s per process:", {w: round(s) for w, s in worker_wall.items()})
    print("\nper file: wall s, compiles, compile s, trace+lower s")
    files = set(by_file) | set(wall)
    for f in sorted(files, key=lambda f: -wall.get(f, 0.0)):
        n, s, tl = by_file.get(f, (0, 0.0, 0.0))
        print(f"  {wall.get(f, 0.0):7.1f} {n:5d} {s:7.1f} {tl:7.1f}  {f}")
    print(f"\ntop {top} tests: compiles, compile s")
    for t, (n, s) in sorted(by_test.items(), key=lambda kv: -kv[1][1])[:top]:
        print(f"  {n:5d} {s:7.1f}  {t}")
    print("\nprograms (> 1 s) compiled for one test only: s, fun, test")
    for k, ts in sorted(users.items(), key=lambda kv: -cost[kv[0]]):
        if len(ts) == 1 and cost[k] > 1.0:
            fun = next(c["fun"] for c in compiles if c["key"] == k)
            print(f"  {cost[k]:6.1f}  {fun}  {next(iter(ts))}")


if __name__ == "__main__":
    summarise(sys.argv[1], *(int(a) for a in sys.argv[2:]))
