"""One Hunt design per call, as the simplex hands them, under each numba threading layer.

    python benchmarks/threading_layers.py            # idle machine
    python benchmarks/threading_layers.py --hog      # beside one CPU-bound process

Each configuration runs in a fresh interpreter (the layer is fixed when numba first launches
threads): 300 calls of 40 feasible designs near G, each after ~0.25 ms of busy Python (the
simplex's bookkeeping between two evaluations), the design's poses shared between the threads
(`evaluate_design_split`) and on one thread (`evaluate_designs`). Prints median and mean ms per
call. The figures of docs/performance.md ("One design on both cores") come from this script.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

CHILD = r"""
import json, sys, time
import numpy as np
from penalopt.mechanisms import AssemblySettings, HuntPlatform
from penalopt.mechanisms import hunt_kernel as hk
from penalopt.engine.tree import split_subtrees
import numba
G = np.array([300.0, 200.0, 200.0, 100.0, 100.0, 50.0, 10.0, 10.0, 10.0, 0.01])
LO = np.array([100, 50, 50, 50, 50, 10, 0, 0, 5, 1e-10])
HI = np.array([500, 300, 300, 200, 200, 100, 20, 50, 50, 1.0])
mech = HuntPlatform("gdi", AssemblySettings(eps={"det": 1e-3}), {"grid": 5})
ws = mech.workspace
rng = np.random.default_rng(1)
x = np.clip(G + rng.normal(0, 0.02, (300, 10)) * (HI - LO), LO, HI)
x = x[mech.evaluate(x).feasible][:40]
split, lengths = split_subtrees(ws.order, ws.parent, numba.get_num_threads())
none = np.full(1, -1)
modes = {
    "split": lambda d: hk.evaluate_design_split(d, ws.offsets, ws.rotations, ws.order, ws.parent, split, lengths,
                                                True, 20, 1e-10, 1e-3, True, none),
    "one thread": lambda d: hk.evaluate_designs(d, ws.offsets, ws.rotations, ws.order, ws.parent,
                                                True, 20, 1e-10, 1e-3, True, none),
}
def busy(seconds):
    end = time.perf_counter() + seconds
    while time.perf_counter() < end:
        pass
out = {"layer": numba.threading_layer()}
for name, f in modes.items():
    f(x[:1])
    ts = []
    for i in range(300):
        busy(250e-6)
        t0 = time.perf_counter()
        f(x[i % len(x)][None, :])
        ts.append(time.perf_counter() - t0)
    out[name] = (1e3 * float(np.median(ts)), 1e3 * float(np.mean(ts)))
print(json.dumps(out))
"""

CONFIGS = {
    "work queue": {"NUMBA_THREADING_LAYER": "workqueue"},
    "GNU OpenMP, default wait policy": {"NUMBA_THREADING_LAYER": "omp", "OMP_WAIT_POLICY": ""},
    "GNU OpenMP, OMP_WAIT_POLICY=PASSIVE (penalopt's choice)": {"NUMBA_THREADING_LAYER": "omp",
                                                               "OMP_WAIT_POLICY": "PASSIVE"},
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--hog", action="store_true", help="run beside one CPU-bound process")
    args = parser.parse_args()
    hog = subprocess.Popen([sys.executable, "-c", "while True: pass"]) if args.hog else None
    try:
        print(f"load {os.getloadavg()[0]:.2f}; {'beside one CPU-bound process' if hog else 'idle'}")
        print(f"{'layer':58s} {'split: median / mean':>22s} {'one thread: median / mean':>27s}")
        for label, env in CONFIGS.items():
            child_env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_THREADING_LAYER", "OMP_WAIT_POLICY")}
            child_env.update({k: v for k, v in env.items() if v})
            res = subprocess.run([sys.executable, "-c", CHILD], env=child_env, cwd=ROOT, capture_output=True,
                                 text=True, check=True)
            got = json.loads(res.stdout.strip().splitlines()[-1])
            s, o = got["split"], got["one thread"]
            print(f"{label:58s} {s[0]:9.3f} / {s[1]:.3f} ms {o[0]:14.3f} / {o[1]:.3f} ms   ({got['layer']})")
    finally:
        if hog is not None:
            hog.kill()


if __name__ == "__main__":
    main()
