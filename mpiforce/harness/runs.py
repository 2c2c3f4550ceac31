"""A finished run file, as the science scripts use it: its scene, ``G``, convergence and a chain bootstrap."""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np

from ..analysis.bootstrap import BatchJackknife, ChainBootstrap
from ..analysis.criteria import finite_max, finite_min
from ..model import PACKINGS
from ..store import read_network_file, read_result


class RunFile:
    """One run file (read through :func:`~mpiforce.store.read_result`).

    Attributes
    ----------
    path : Path
    result : RunResult
    scene : dict
        The scene's TOML, parsed (``scene["packing"]["mu"]``).
    G, G_err, x : ndarray, shape (L, M)
    L, M : int
    F : float
    rhat : float
        Worst split R-hat of the loaded ensemble.
    min_ess : float
        Smallest batch-means ESS of the loaded ensemble.
    warnings : list of str
    """

    def __init__(self, path):
        self.path = Path(path)
        self.result = r = read_result(path)
        self.scene = tomllib.loads(r.scene)
        self.G, self.G_err, self.x = r.G, r.G_err, r.x
        self.L, self.M = self.G.shape
        self.F = float(self.scene["load"]["overload"])
        self.rhat = finite_max(r.loaded.rhat_W, default=np.nan)
        self.min_ess = finite_min(r.loaded.ess_W, default=np.nan)
        self.warnings = r.warnings
        self.final_t = r.loaded.chains.final_t if r.loaded.chains is not None else None
        self._bootstrap = None

    @property
    def convergence(self) -> str:
        """``"worst R-hat / smallest bulk ESS"`` of the loaded ensemble (split and rank R-hat): a table's cell."""
        loaded = self.result.loaded
        rank = np.nanmax(loaded.rhat_rank_W) if loaded.rhat_rank_W is not None else np.nan
        bulk = np.nanmin(loaded.ess_bulk_W) if loaded.ess_bulk_W is not None else np.nan
        return f"{max(np.nanmax(loaded.rhat_W), rank):.3f} / {bulk:.0f}"

    @property
    def precision(self) -> str:
        """``"chains x recorded sweeps"`` of the run (a target run's sweeps as it stopped, not its round)."""
        s = self.scene["sampler"]
        return f"{s['chains']} x {self.recorded_sweeps}"

    @property
    def recorded_sweeps(self) -> int:
        """Sweeps per chain after burn-in (the longest chain's, as the run stopped)."""
        done = self.result.loaded.chains.sweeps_done if self.result.loaded.chains is not None else None
        if done is None:
            return int(self.scene["sampler"]["sweeps"])
        return int(np.max(done)) - int(self.scene["sampler"]["burn_in"])

    @property
    def kind(self) -> str:
        return self.scene["packing"]["kind"]

    @property
    def packing(self):
        """The run's packing (a :class:`~mpiforce.model.Packing`), from its scene (a network's file read again)."""
        values = dict(self.scene["packing"])
        return PACKINGS[values.pop("kind")].from_parameters(values, read_network_file)

    def bootstrap(self, fn, n: int, rng):
        """``fn(G)`` and its standard deviation over ``n`` chain-bootstrap resamples."""
        if self._bootstrap is None:
            self._bootstrap = ChainBootstrap.from_run(self.result, self.F)
        return self._bootstrap.estimate(fn, n, rng)

    def jackknife(self, fn):
        """``fn(G)`` and its batch-jackknife standard error (:class:`~mpiforce.analysis.bootstrap.BatchJackknife`)."""
        return BatchJackknife.from_run(self.result, self.F).estimate(fn)
