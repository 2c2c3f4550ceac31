"""Check that (Ta - Tb)/2 coordinates sample the same ensemble as Ta: mean W grain by grain, 4 x 100,000 sweeps each.

Usage: .venv/bin/python studies/free_variables_check.py   (quoted in studies/results/speed_free_variables_L10.md)
"""
import sys; sys.path.insert(0, "studies")
import numpy as np
from free_variables import reparametrised
from mpiforce import rectangular_packing
from mpiforce.analysis.diagnostics import varies
from mpiforce.chains import ChainSettings, run_chains
from mpiforce.analysis.convergence import autocorrelation_times
P0 = rectangular_packing(10, overload=3.0, mu=0.5)
rows = np.arange(P0.width, P0.layers * P0.width); rows = rows[varies(P0, rows)]
out = {}
for name, P in (("Ta", P0), ("Ta-Tb", reparametrised(P0, "Ta-Tb"))):
    ch = run_chains(P, ChainSettings("coordinate-hit-and-run", 100000, 10000, 2, trace_draws=4096), range(4), 0, rows)
    tr = np.array([c.trace.used() for c in ch])
    taus, _ = autocorrelation_times(tr, ch[0].trace.thin)
    m = tr.reshape(-1, tr.shape[2]).mean(0); v = tr.reshape(-1, tr.shape[2]).var(0)
    taus = np.where(np.isfinite(taus), taus, ch[0].trace.thin)
    se = np.sqrt(v * taus / (4 * 100000))
    out[name] = (m, se)
    print(name, "tau max", np.nanmax(taus))
z = (out["Ta"][0] - out["Ta-Tb"][0]) / np.sqrt(out["Ta"][1]**2 + out["Ta-Tb"][1]**2)
print("mean diff z: max |z|", np.nanmax(np.abs(z)), "rms", np.sqrt(np.nanmean(z**2)), "n", len(z))
