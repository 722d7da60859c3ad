"""Engine timings of several source trees interleaved in ONE process: the before/after ratio of an engine change.

    python scripts/bench_ab.py ROUNDS INSTANCES TREE:LABEL [TREE:LABEL ...]     (the first tree is the baseline)

Each TREE is a checkout (a `git worktree add --detach DIR COMMIT`); its `wormti` package is copied to
/tmp/wormti-ab/LABEL/w_LABEL and imported under that name (the package imports only relatively). Taichi is
initialised once, by the first tree, and the others' runtimes are told so. Every round runs each tree's engine on its
own `bench_batch(INSTANCES, 601, 2000)` (fresh load, the run's launches, compile excluded) in rotating order, so the
noise of a shared machine falls on every tree alike; it prints one JSON line: per tree the best and median seconds
and the median of the per-round ratios baseline time / tree time (> 1: faster than the baseline).
Environment: THREADS (default 2), CPU=1 to time process CPU seconds instead of wall seconds, ROTATION=rocking or
constant the batch's top drive (trees with engineering.md §18; default fixed), STEPS (default 2000).
"""
import importlib
import json
import os
import shutil
import sys
import time


def main() -> None:
    rounds, n_inst = int(sys.argv[1]), int(sys.argv[2])
    specs = [a.rsplit(":", 1) for a in sys.argv[3:]]
    threads = int(os.environ.get("THREADS", "2"))
    clock = time.process_time if os.environ.get("CPU") else time.perf_counter
    rotation, steps = os.environ.get("ROTATION", "fixed"), int(os.environ.get("STEPS", "2000"))
    runs = []
    ti = None
    for tree, label in specs:
        root = f"/tmp/wormti-ab/{label}"
        shutil.rmtree(root, ignore_errors=True)
        shutil.copytree(f"{tree}/wormti", f"{root}/w_{label}")
        sys.path.insert(0, root)
        new = os.path.isdir(f"{root}/w_{label}/studies")  # the layout of issue #11 (before it: flat modules)
        be = importlib.import_module(f"w_{label}.engine.backend" if new else f"w_{label}.backend")
        bench = importlib.import_module(f"w_{label}.studies.bench" if new else f"w_{label}.bench")
        em = importlib.import_module(f"w_{label}.engine.engine" if new else f"w_{label}.kernels")
        lay = importlib.import_module(f"w_{label}.engine.layout" if new else f"w_{label}.kernels")
        if ti is None:
            be.init("cpu", threads)
            ti = be.taichi()
        elif hasattr(be, "RUNTIME"):
            be.RUNTIME.config = be.BackendConfig.of("cpu", threads)
        else:
            be._current = be.BackendConfig("cpu", threads)
        batch = bench.bench_batch(n_inst, 601, steps, *([rotation] if rotation != "fixed" else []))
        eng = em.engine_for(batch.n_instances, batch.n_nodes, batch.n_shakers)
        every = batch.output_every
        eng.load(batch)
        if hasattr(type(eng), "chunks"):
            spans = list(eng.chunks(every, batch.n_steps))
        else:
            chunk = lay.SAMPLES_PER_CHUNK * every
            spans = [(k, min(chunk, every + batch.n_steps - k)) for k in range(every, every + batch.n_steps, chunk)]
        eng.advance(0, every)
        ti.sync()  # compiled
        runs.append((label, eng, batch, spans))
    times = {r[0]: [] for r in runs}
    for k in range(rounds):
        for label, eng, batch, spans in runs[k % len(runs):] + runs[:k % len(runs)]:
            eng.load(batch)
            eng.advance(0, batch.output_every)
            ti.sync()
            t0 = clock()
            for a, n in spans:
                eng.advance(a, n)
            ti.sync()
            times[label].append(clock() - t0)
    base = runs[0][0]
    out = {"time": time.strftime("%Y-%m-%d %H:%M:%S"), "instances": n_inst, "nodes": 601, "steps": steps,
           "rotation": rotation, "threads": threads, "rounds": rounds, "load_average": os.getloadavg()[0],
           "baseline": base}
    for label, ts in times.items():
        s = sorted(ts)
        ratios = sorted(a / b for a, b in zip(times[base], ts))
        out[label] = {"best_s": round(s[0], 4), "median_s": round(s[len(s) // 2], 4),
                      "node_updates_per_s_median": n_inst * 601 * steps / s[len(s) // 2],
                      "speed_vs_baseline": round(ratios[len(ratios) // 2], 3),
                      "speed_vs_baseline_range": [round(ratios[0], 3), round(ratios[-1], 3)]}
    print(json.dumps(out))


if __name__ == "__main__":
    main()
