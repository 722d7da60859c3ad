"""The fixed-node-count check of docs/reach.md: the window-mean WOB at candidate depths run as one batch of one
node count (each depth at spacing D / (N - 1), as the reach search runs them) against each depth run alone at the
case's own spacing (N = ceil(D / h) + 1), and the reach (secant root of WOB - target) each gives.

    python docs/reach/fixed_n_check.py [MU_D ...]
"""

from __future__ import annotations

import json
import sys
import time
import warnings

import numpy as np

from wormti.limits.reach import ReachRequest, nodes_for, quasi_static_reach, run_candidates, with_friction
from wormti.model.casefile import load_case

warnings.simplefilter("ignore")
case0, _ = load_case("sweeps/cases/reach_well_4200.toml")
req = ReachRequest(wob_target_n=5e4, start_m=2500, stop_m=16000)
out = []
for mu in [float(x) for x in sys.argv[1:]] or [0.25]:
    case = with_friction(case0, mu)
    r0, _ = quasi_static_reach([case], req)
    # four depths across the tools' gain (the search's first step spans [r0, r0 + ~800 m])
    depths = r0[0] + np.array([0.0, 250.0, 500.0, 750.0])
    t0 = time.perf_counter()
    w_batch, _, w0, _, rec = run_candidates([case] * 4, depths, req, "taichi", "cpu", None)
    t_batch = time.perf_counter() - t0
    w_alone = np.array([run_candidates([case], depths[i:i + 1], req, "taichi", "cpu", None)[0][0] for i in range(4)])
    own = [nodes_for(d, case.numerics.node_spacing_m) for d in depths]

    def root(w, depths=depths):
        g = w - req.wob_target_n
        k = int(np.flatnonzero(g < 0)[0]) if (g < 0).any() else len(g) - 1
        return float(depths[k - 1] + g[k - 1] / (g[k - 1] - g[k]) * (depths[k] - depths[k - 1]))

    row = {"mu_d": mu, "depth_m": depths.tolist(), "batch_nodes": rec[0]["nodes"], "own_nodes": own,
           "batch_spacing_m": (depths / (rec[0]["nodes"] - 1)).tolist(), "wob_batch_n": w_batch.tolist(),
           "wob_alone_n": w_alone.tolist(), "tools_off_wob_n": w0.tolist(), "reach_batch_m": root(w_batch),
           "reach_alone_m": root(w_alone), "batch_seconds": t_batch}
    out.append(row)
    print(json.dumps(row))
