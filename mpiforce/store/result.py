"""The run file (docs/reference.md, "The run file"): the only code that spells its dataset and attribute names.

A run's result is a :class:`RunResult`: geometry, the response, one
:class:`EnsembleResult` per ensemble (estimates, diagnostics and, where the
ensemble was sampled, its :class:`ChainTables`), and the run's identity.
:func:`write_result` writes one, :func:`read_result` reads one back; every
other module, script and test goes through them.

Two writers give the same datasets and values (only the ``writer``
attribute differs): ``"gather"`` (rank 0 collects every chain's rows and
writes alone) and ``"mpio"`` (all ranks open the file with parallel HDF5;
the structure is created collectively, each rank writes its own chains'
rows).  Either writes ``PATH.partial`` and renames it over ``PATH`` when
complete.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import stat
import time
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

from .files import (WRITE_ERRORS, OutputFileError, check_regular_input, check_space, publish, reserve_partial,
                    write_error_reason, written_new)

ENSEMBLES = ("loaded", "reference")


@dataclass
class PerRank:
    """The rows of a one-row-per-chain dataset that this rank holds.

    Attributes
    ----------
    shape : tuple
        Shape of the whole dataset, ``(n_chains, ...)``.
    rows : dict
        ``{global chain index: row}``; rows no rank holds are NaN.
    """

    shape: tuple
    rows: dict

    def full(self) -> np.ndarray:
        out = np.full(self.shape, np.nan)
        for index, value in self.rows.items():
            out[index] = value
        return out


@dataclass
class ChainTables:
    """``/chains/<ensemble>``: what each chain of a sampled ensemble ended with.

    Shapes: ``C`` chains, ``B`` batches, ``n`` recorded grains, ``D`` trace
    rows, ``d`` parameters.

    Attributes
    ----------
    sweeps_done, batch_size, trace_thin, trace_draws : ndarray, shape (C,)
        Sweeps done (burn-in included), the Welford batch size, the trace's
        thinning and its number of real draws.
    batch_count : ndarray, shape (C, B)
    batch_mean, batch_m2 : ndarray, shape (C, B, n)
        Each chain's per-batch Welford summaries of ``W``.
    recorded_grains : ndarray of int, shape (n,)
        Flat grain index ``i M + j`` of each recorded ``W``.
    trace : ndarray, shape (C, D, n), or PerRank while writing
        Thinned draws; rows past ``trace_draws`` are NaN.
    final_t : ndarray, shape (C, d), or PerRank while writing
        Each chain's last point.
    radius : ndarray, shape (C,), or None
        The ball walk's frozen radius (ball walk only).
    """

    sweeps_done: np.ndarray
    batch_count: np.ndarray
    batch_mean: np.ndarray
    batch_m2: np.ndarray
    batch_size: np.ndarray
    trace_thin: np.ndarray
    trace_draws: np.ndarray
    recorded_grains: np.ndarray
    trace: object
    final_t: object
    radius: np.ndarray | None = None


@dataclass
class SamplingInfo:
    """Attributes of a sampled ensemble's group: accuracy of the points and the trace's verdicts.

    Attributes
    ----------
    max_slack_drift : float
        Largest relative drift of the incrementally updated slacks.
    max_violation : float
        Worst relative violation ``-s / scale`` of a checked point (negative: inside).
    degenerate_chords : int
    acceptance : float
        Accepted moves per step over the recorded sweeps.
    tau_status : list of str
        Per recorded grain, why ``tau_W`` is or is not given.
    trace_floor_grains : int
        Recorded grains whose ``mcse_W`` the traces raised above the batch
        means (a run short against ``tau``; see ``with_trace_floor``).
    """

    max_slack_drift: float
    max_violation: float
    degenerate_chords: int
    acceptance: float
    tau_status: list
    trace_floor_grains: int = 0


@dataclass
class EnsembleResult:
    """``/ensembles/<name>``: estimates of ``W`` over the packing, each of shape (L, M).

    ``mcse_W``, ``ess_W`` come from batch means (the estimator behind
    ``G_err``); ``rhat_W`` is the split R-hat from the Welford batches.
    ``rhat_rank_W``, ``ess_bulk_W``, ``ess_tail_W`` (arviz on the traces)
    and ``tau_W`` (sweeps) exist only for a sampled ensemble, as do
    ``info`` and ``chains``.  Unrecorded grains are NaN.
    """

    mean_W: np.ndarray
    mcse_W: np.ndarray
    ess_W: np.ndarray
    rhat_W: np.ndarray
    var_W: np.ndarray
    sampled: bool
    draws: int
    rhat_rank_W: np.ndarray | None = None
    rhat_tail_W: np.ndarray | None = None
    ess_bulk_W: np.ndarray | None = None
    ess_tail_W: np.ndarray | None = None
    tau_W: np.ndarray | None = None
    info: SamplingInfo | None = None
    chains: ChainTables | None = None
    mean_f: np.ndarray | None = None
    mcse_f: np.ndarray | None = None
    P_f: np.ndarray | None = None
    P_f_err: np.ndarray | None = None
    stress: np.ndarray | None = None
    stress_mcse: np.ndarray | None = None


@dataclass
class NetworkGeometry:
    """``/geometry`` of a network run (docs/networks.md): the network itself, beside the ``(1, n)`` grid of ``W``.

    With it, each :class:`EnsembleResult` has ``mean_f`` and ``mcse_f``,
    shape (n_f,): every force in the order of ``force``; ``stress`` (n, 3),
    the mean coarse-grained stress of every grain (``sxx, syy, sxy``), and
    ``stress_mcse`` its MCSE; and,
    where sampled, ``P_f`` and ``P_f_err`` (bins,), the distribution of
    ``f / <f>`` over the grain-grain normal forces on bins centred at ``f_bin``
    (``mpiforce.analysis.network``).

    Attributes
    ----------
    position : ndarray, shape (n, 2)
        Grain centres; grain ``g`` is ``j = g`` of the ``(1, n)`` datasets.
    radius : ndarray, shape (n,)
    external : ndarray, shape (n, 2)
        The file's external force on each grain (the reference load).
    contacts : ndarray of int, shape (c, 2)
    supports : ndarray of int, shape (s,)
    support_normal : ndarray, shape (s, 2)
    normal : ndarray, shape (c + s, 2)
        Unit normal of every contact (from its ``i`` to its ``j``, minimum image) and support (into its grain).
    force : list of str, length n_f
        What each force is: ``"N c3 (4-9)"``, ``"T s0 (grain 2)"``: every
        contact's normal force, then every support's, then (with friction)
        the tangential ones in the same order.
    """

    position: np.ndarray
    radius: np.ndarray
    external: np.ndarray
    contacts: np.ndarray
    supports: np.ndarray
    support_normal: np.ndarray
    normal: np.ndarray
    force: list
    f_bin: np.ndarray | None = None


@dataclass
class RunResult:
    """Everything one run file holds.

    Attributes
    ----------
    x : ndarray, shape (L, M)
        Position of each grain relative to the loaded one.
    z : ndarray of int, shape (L,)
        Depths 1..L.
    recorded : ndarray of bool, shape (L,)
        Which depths were recorded.
    G, G_err : ndarray, shape (L, M)
        Mean response and its one-sigma Monte Carlo error.
    loaded, reference : EnsembleResult
    scene : str
        The scene as TOML, every default filled in.
    identity : str
        What a checkpoint or a later ``--resume`` must match.
    version : str
    ranks, segments, steps : int
    wall_seconds : float
    baseline, writer, estimator, stop_reason, method : str
    warnings : list of str
    """

    x: np.ndarray
    z: np.ndarray
    recorded: np.ndarray
    G: np.ndarray
    G_err: np.ndarray
    loaded: EnsembleResult
    reference: EnsembleResult
    scene: str
    identity: str
    version: str
    ranks: int
    wall_seconds: float
    segments: int
    steps: int
    baseline: str
    writer: str
    estimator: str
    stop_reason: str
    method: str
    warnings: list = field(default_factory=list)
    network: NetworkGeometry | None = None

    @property
    def ensembles(self) -> dict:
        """``{"loaded": ..., "reference": ...}``."""
        return {"loaded": self.loaded, "reference": self.reference}

    @property
    def x_order(self) -> np.ndarray:
        """Per layer, the grains in order of increasing ``x``, shape (L, M): ``x[i, x_order[i]]`` is sorted.

        ``x`` is in lattice order and wraps at the seam; plot ``x[i, x_order[i]]``
        against ``G[i, x_order[i]]``.  Stored as ``/geometry/x_order``.
        """
        return np.argsort(self.x, axis=1, kind="stable")


_ROOT_ATTRS = ("scene", "identity", "version", "ranks", "wall_seconds", "segments", "steps", "baseline", "writer",
               "estimator", "stop_reason", "warnings", "method")
_ESTIMATES = ("mean_W", "mcse_W", "ess_W", "rhat_W", "var_W")
_DIAGNOSTICS = ("rhat_rank_W", "rhat_tail_W", "ess_bulk_W", "ess_tail_W", "tau_W")
_CHAIN_TABLES = ("sweeps_done", "batch_count", "batch_mean", "batch_m2", "batch_size", "trace_thin", "trace_draws",
                 "recorded_grains")
_PER_CHAIN = ("trace", "final_t")
_REQUIRED = ("response/G", "response/G_err", "geometry/x", "geometry/z") + tuple(
    f"ensembles/{name}/{key}" for name in ENSEMBLES for key in _ESTIMATES)


# Units, descriptions and named dimensions of every dataset, by its path with the ensemble's name as ``*``.
# Forces are in the scene's own unit, that of load.pressure and load.overload.
_GRID = ("z", "j")
_PER_CHAIN_ROW = ("chain",)
_DATASET_META = {
    "/z": ("1", "depth z = i + 1 of layer i (1: the loaded top layer); dimension scale of every (L, M) dataset",
           ("z",)),
    "/j": ("1", "index j of a grain in its layer (lattice order, periodic mod M); dimension scale of every "
                "(L, M) dataset; grain (i, j) sits at /geometry/x[i, j]", ("j",)),
    "/geometry/x": ("grain spacing", "horizontal position of grain (i, j) relative to the loaded grain, in lattice "
                                     "order (with periodic sides wrapped into [-M/2, M/2) at the seam, docs/model.md); "
                                     "sort a layer with /geometry/x_order to plot it", _GRID),
    "/geometry/x_order": ("1", "per layer, the indices j in order of increasing x: x[i, x_order[i]] is sorted",
                          _GRID),
    "/geometry/z": ("1", "depth z = i + 1 of layer i, 1..L", ("z",)),
    "/geometry/recorded": ("1", "true where the depth was recorded (sampler.layers); other depths are NaN",
                           ("z",)),
    "/response/G": ("1", "mean response G = (<W>_loaded - <W>_reference) / F of grain (i, j) to the overload F",
                    _GRID),
    "/response/G_err": ("1", "one-sigma Monte Carlo standard error of G (batch means pooled over chains, raised "
                             "where the traces show a run short against tau)", _GRID),
    "/ensembles/*/mean_W": ("force", "ensemble mean of W, the vertical force on grain (i, j) from above", _GRID),
    "/ensembles/*/mcse_W": ("force", "Monte Carlo standard error of mean_W (batch means, pooled over chains; "
                                     "0 where exact)", _GRID),
    "/ensembles/*/ess_W": ("draws", "effective sample size var_W / mcse_W^2 (inf where exact)", _GRID),
    "/ensembles/*/rhat_W": ("1", "classic split R-hat over half-chains (NaN where W is constant or exact)", _GRID),
    "/ensembles/*/var_W": ("force^2", "variance of W over the ensemble", _GRID),
    "/ensembles/*/rhat_rank_W": ("1", "arviz's rank-normalised R-hat on the thinned traces (the larger of bulk "
                                      "and tail)", _GRID),
    "/ensembles/*/rhat_tail_W": ("1", "arviz's folded (tail) split R-hat on the thinned traces", _GRID),
    "/ensembles/*/ess_bulk_W": ("draws", "arviz's bulk ESS on the thinned traces (counts thinned draws)", _GRID),
    "/ensembles/*/ess_tail_W": ("draws", "arviz's tail ESS on the thinned traces (counts thinned draws)", _GRID),
    "/ensembles/*/tau_W": ("sweeps", "integrated autocorrelation time (Sokal's window); NaN where the trace cannot "
                                     "support it, see the group attribute tau_status", _GRID),
    "/chains/chain": ("1", "global chain index; dimension scale", ("chain",)),
    "/chains/draw": ("1", "row of the thinned trace; dimension scale (rows past a chain's trace_draws are NaN "
                          "padding)", ("draw",)),
    "/chains/batch": ("1", "Welford batch index; dimension scale (unused batches have count 0)", ("batch",)),
    "/chains/grain": ("1", "flat index i M + j of each recorded grain; dimension scale of the traces", ("grain",)),
    "/chains/parameter": ("1", "index of a free parameter t of the polytope; dimension scale", ("parameter",)),
    "/chains/*/sweeps_done": ("sweeps", "sweeps each chain has done, burn-in included", _PER_CHAIN_ROW),
    "/chains/*/batch_count": ("sweeps", "recorded sweeps in each Welford batch", ("chain", "batch")),
    "/chains/*/batch_mean": ("force", "mean of W over each Welford batch", ("chain", "batch", "grain")),
    "/chains/*/batch_m2": ("force^2", "sum of squared deviations of W from the batch mean (Welford's M2)",
                           ("chain", "batch", "grain")),
    "/chains/*/batch_size": ("sweeps", "each chain's current Welford batch size", _PER_CHAIN_ROW),
    "/chains/*/trace_thin": ("sweeps", "recorded sweeps between stored trace draws", _PER_CHAIN_ROW),
    "/chains/*/trace_draws": ("draws", "real draws in each chain's trace; rows past it are NaN padding",
                              _PER_CHAIN_ROW),
    "/chains/*/recorded_grains": ("1", "flat index i M + j of each recorded grain (as /chains/grain)", ("grain",)),
    "/chains/*/trace": ("force", "thinned draws of W per chain; draws past trace_draws[chain] are NaN padding, "
                                 "not samples", ("chain", "draw", "grain")),
    "/chains/*/final_t": ("force", "each chain's last point t (the free contact forces)", ("chain", "parameter")),
    "/chains/*/radius": ("force", "the ball walk's radius, frozen after burn-in", _PER_CHAIN_ROW),
    # A network run's (docs/networks.md): the grid is one layer of every grain, j = the grain's index.
    "/xy": ("1", "component of a vector: 0 = x, 1 = y (up); dimension scale", ("xy",)),
    "/end": ("1", "end of a contact: 0 = its grain i, 1 = its grain j; dimension scale", ("end",)),
    "/contact": ("1", "index of a contact between two grains, in file order; dimension scale", ("contact",)),
    "/support": ("1", "index of a fixed support, in file order; dimension scale", ("support",)),
    "/site": ("1", "index of a contact (0..c-1) or of a support (c..c+s-1); dimension scale", ("site",)),
    "/force": ("1", "index of a force of the network (see /geometry/force_label); dimension scale", ("force",)),
    "/geometry/position": ("length (the network file's unit)", "centre (x, y) of grain j, y up", ("j", "xy")),
    "/geometry/radius": ("length (the network file's unit)", "radius of grain j", ("j",)),
    "/geometry/external": ("force", "the network file's external force (x, y) on grain j: the reference load",
                           ("j", "xy")),
    "/geometry/contacts": ("1", "grains (i, j) of each contact; its normal runs from i to j", ("contact", "end")),
    "/geometry/supports": ("1", "grain each fixed support touches", ("support",)),
    "/geometry/support_normal": ("1", "unit normal of each support, pointing into its grain", ("support", "xy")),
    "/geometry/normal": ("1", "unit normal of every contact (from its grain i to its grain j, minimum image), "
                              "then of every support (into its grain)", ("site", "xy")),
    "/geometry/force_label": ("1", "what each force is: N or T, then the contact (c, grains i-j) or support "
                                   "(s, grain)", ("force",)),
    "/ensembles/*/mean_f": ("force", "ensemble mean of every force of the network: the normal force of every "
                                     "contact, then every support; then the tangential ones (frictional)",
                            ("force",)),
    "/f_bin": ("1", "centre of a bin of f / <f> (bins of equal width from 0); dimension scale", ("f_bin",)),
    "/stress_component": ("1", "component of a grain's stress: 0 = sigma_xx, 1 = sigma_yy, 2 = sigma_xy; "
                               "dimension scale", ("stress_component",)),
    "/ensembles/*/P_f": ("1", "probability density of f / <f>, the normal forces between grains (supports left "
                              "out) over <f>, pooled over contacts and stored draws", ("f_bin",)),
    "/ensembles/*/P_f_err": ("1", "one-sigma error of P_f: standard deviation of the chains' densities over "
                                  "sqrt(chains)", ("f_bin",)),
    "/ensembles/*/stress": ("force / length", "mean coarse-grained stress of grain j, (1 / pi r^2) sum_c r_c (x) "
                                              "f_c, compression positive (from mean_f)", ("j", "stress_component")),
    "/ensembles/*/stress_mcse": ("force / length", "Monte Carlo standard error of stress (batch means of the stress "
                                                   "of each batch's mean forces, pooled over chains)",
                                 ("j", "stress_component")),
    "/ensembles/*/mcse_f": ("force", "Monte Carlo standard error of mean_f (batch means, pooled over chains)",
                            ("force",)),
}
_SCALES = ("/z", "/j", "/chains/chain", "/chains/draw", "/chains/batch", "/chains/grain", "/chains/parameter",
           "/xy", "/end", "/contact", "/support", "/site", "/force", "/f_bin", "/stress_component")


def describe_dataset(path: str) -> tuple:
    """``(units, description, dimension names)`` of the run file's dataset at ``path`` (``"/response/G"``).

    Other formats that carry the same quantities (the arviz export) take
    their units and descriptions from here.
    """
    return _DATASET_META[_meta_key(path)]


def _meta_key(path: str) -> str:
    """``path`` with an ensemble's name as ``*`` (``/ensembles/*/mean_W``)."""
    parts = path.split("/")
    if len(parts) == 4 and parts[2] in ENSEMBLES:
        parts[2] = "*"
    return "/".join(parts)


def _scales(result: RunResult) -> dict:
    """The dimension scales' values, by path (the chains' only where an ensemble was sampled)."""
    L, M = result.x.shape
    out = {"/z": np.asarray(result.z), "/j": np.arange(M)}
    tables = next((e.chains for e in result.ensembles.values() if e.chains is not None), None)
    if tables is not None:
        C, B, n = np.shape(tables.batch_mean)
        out.update({"/chains/chain": np.arange(C), "/chains/draw": np.arange(tables.trace.shape[1]),
                    "/chains/batch": np.arange(B), "/chains/grain": np.asarray(tables.recorded_grains),
                    "/chains/parameter": np.arange(tables.final_t.shape[1])})
    net = result.network
    if net is not None:
        out.update({"/xy": np.arange(2), "/end": np.arange(2), "/contact": np.arange(len(net.contacts)),
                    "/support": np.arange(len(net.supports)), "/site": np.arange(len(net.normal)),
                    "/force": np.arange(len(net.force)), "/stress_component": np.arange(3)})
        if net.f_bin is not None:
            out["/f_bin"] = np.asarray(net.f_bin)
    return out


def _describe(f) -> None:
    """Units, descriptions and named dimensions on every dataset of ``f``; the same calls on every rank (mpio).

    The scales make ``xarray.open_datatree(path, engine="h5netcdf")`` give
    every array named axes (netCDF-4 sees a dimension in its group and
    every group below, hence the spatial scales at the root).
    """
    scales = {}
    for path in _SCALES:
        if path in f:
            scales[path.rsplit("/", 1)[1]] = f[path]
            f[path].make_scale(path.rsplit("/", 1)[1])
    names = []
    f.visititems(lambda name, obj: names.append("/" + name) if isinstance(obj, h5py.Dataset) else None)
    for path in sorted(names):
        if _meta_key(path) not in _DATASET_META:
            continue  # a dataset added without its entry above: tests/test_self_describing.py says which
        units, description, dims = describe_dataset(path)
        ds = f[path]
        ds.attrs["units"] = units
        ds.attrs["description"] = description
        if path in _SCALES:
            continue
        for axis, dim in enumerate(dims):
            ds.dims[axis].attach_scale(scales[dim])
            ds.dims[axis].label = dim


def _layout(result: RunResult):
    """``(datasets, per_chain, root attributes, group attributes)`` of a result, by their paths in the file."""
    datasets = {"/geometry/x": result.x, "/geometry/x_order": result.x_order, "/geometry/z": result.z,
                "/geometry/recorded": result.recorded, "/response/G": result.G, "/response/G_err": result.G_err,
                **_scales(result)}
    per_chain, groups = {}, {}
    for name, ens in result.ensembles.items():
        g = f"/ensembles/{name}"
        for key in _ESTIMATES:
            datasets[f"{g}/{key}"] = getattr(ens, key)
        for key in ("mean_f", "mcse_f", "P_f", "P_f_err", "stress", "stress_mcse"):
            if getattr(ens, key) is not None:
                datasets[f"{g}/{key}"] = getattr(ens, key)
        attrs = {"sampled": ens.sampled, "draws": ens.draws}
        if ens.chains is not None:
            for key in _DIAGNOSTICS:
                datasets[f"{g}/{key}"] = getattr(ens, key)
            c = f"/chains/{name}"
            for key in _CHAIN_TABLES:
                datasets[f"{c}/{key}"] = getattr(ens.chains, key)
            if ens.chains.radius is not None:
                datasets[f"{c}/radius"] = ens.chains.radius
            for key in _PER_CHAIN:
                per_chain[f"{c}/{key}"] = getattr(ens.chains, key)
            attrs.update(dataclasses.asdict(ens.info))
        groups[g] = attrs
    net = result.network
    if net is not None:
        datasets.update({"/geometry/position": net.position, "/geometry/radius": net.radius,
                         "/geometry/external": net.external, "/geometry/contacts": net.contacts,
                         "/geometry/supports": net.supports, "/geometry/support_normal": net.support_normal,
                         "/geometry/normal": net.normal,
                         # fixed-length ASCII: parallel HDF5 (the mpio writer) cannot write variable-length strings
                         "/geometry/force_label": np.array([str(v).encode() for v in net.force], dtype="S")})
    root = {key: getattr(result, key) for key in _ROOT_ATTRS}
    return datasets, per_chain, root, groups


# The root attribute holding the digest of a run file's contents (every dataset's values, every attribute of
# the root and of /ensembles/*), so that a changed byte is found where the file is read.
DIGEST_ATTR = "content_sha256"


def _canon(value):
    """An attribute's value as plain JSON-able data, the same before writing and after reading it back."""
    if isinstance(value, bytes):
        return value.decode(errors="replace")
    if isinstance(value, np.ndarray):
        return [_canon(v) for v in value.tolist()]
    if isinstance(value, (list, tuple)):
        return [_canon(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value


def _array_hash(a) -> bytes:
    a = np.ascontiguousarray(a)
    return hashlib.sha256(f"{a.dtype.str}|{a.shape}|".encode() + a.tobytes()).digest()


def _row_hashes(rows: dict, shape) -> dict:
    """``{chain index: hash}`` of a per-chain dataset's rows (float64)."""
    return {i: _array_hash(np.asarray(v, dtype=np.float64).reshape(shape[1:])) for i, v in rows.items()}


def content_digest(datasets: dict, per_chain_rows: dict, root: dict, groups: dict) -> str:
    """SHA-256 of a run file's contents, the same whether computed from a result or from the file.

    Parameters
    ----------
    datasets : dict
        ``{path: array}`` of every dataset but the per-chain ones.
    per_chain_rows : dict
        ``{path: (shape, [hash of row 0, row 1, ...])}`` of the per-chain
        datasets (``trace``, ``final_t``), so that the ranks of the
        ``mpio`` writer each hash their own rows.
    root, groups : dict
        Root attributes (without the digest) and ``{group: attributes}``.
    """
    h = hashlib.sha256()
    for path in sorted(set(datasets) | set(per_chain_rows)):
        h.update(path.encode() + b"|")
        if path in per_chain_rows:
            shape, rows = per_chain_rows[path]
            h.update(f"rows|{tuple(shape)}|".encode() + b"".join(rows))
        else:
            h.update(_array_hash(datasets[path]))
    attrs = {"/": {k: _canon(v) for k, v in root.items() if k != DIGEST_ATTR},
             **{g: {k: _canon(v) for k, v in a.items()} for g, a in groups.items()}}
    h.update(json.dumps(attrs, sort_keys=True, default=str).encode())
    return h.hexdigest()


def _digest_of_result(datasets, per_chain, root, groups, comm) -> str:
    """:func:`content_digest` of what is about to be written; per-chain rows hashed where they are (collective)."""
    rows = {}
    for name, value in per_chain.items():
        if isinstance(value, PerRank):
            mine = _row_hashes(value.rows, value.shape)
            parts = comm.allgather(mine) if comm is not None and comm.size > 1 else [mine]
            merged = {}
            for part in parts:
                merged.update(part)
            nan_row = _array_hash(np.full(value.shape[1:], np.nan))
            rows[name] = (value.shape, [merged.get(i, nan_row) for i in range(value.shape[0])])
        else:
            full = np.asarray(value, dtype=np.float64)
            rows[name] = (full.shape, [_array_hash(r) for r in full])
    return content_digest(datasets, rows, root, groups)


def _digest_of_file(f) -> str:
    """:func:`content_digest` of an open run file."""
    datasets, rows = {}, {}
    names = []
    f.visititems(lambda name, obj: names.append("/" + name) if isinstance(obj, h5py.Dataset) else None)
    for path in names:
        value = f[path][()]
        if path.startswith("/chains/") and path.rsplit("/", 1)[1] in _PER_CHAIN:
            full = np.asarray(value, dtype=np.float64)
            rows[path] = (full.shape, [_array_hash(r) for r in full])
        else:
            datasets[path] = value
    groups = {f"/ensembles/{name}": dict(f[f"ensembles/{name}"].attrs) for name in ENSEMBLES
              if f"ensembles/{name}" in f}
    return content_digest(datasets, rows, dict(f.attrs), groups)


def verify_digest(path) -> str | None:
    """Why the run file at ``path`` does not match its stored digest, or None (it does, or it has none)."""
    try:
        with h5py.File(check_regular_input(path, "an mpiforce run file"), "r") as f:
            stored = _plain(f.attrs.get(DIGEST_ATTR))
            if stored is None:
                return None
            return None if _digest_of_file(f) == stored else "its contents do not match the digest stored in it"
    except (OSError, ValueError, KeyError, TypeError, RuntimeError, OutputFileError) as exc:
        return f"unreadable ({exc.__class__.__name__})"


def _attr(value):
    """A list of strings stays one, even when empty (h5py would store [] as float64)."""
    if isinstance(value, (list, tuple)):
        return np.array([str(v) for v in value], dtype=h5py.string_dtype())
    return value


def _set_attrs(f, root, groups):
    """Root and group attributes, then every dataset's units, description and dimensions (:func:`_describe`)."""
    for key, value in root.items():
        f.attrs[key] = _attr(value)
    for group, items in groups.items():
        for key, value in items.items():
            f[group].attrs[key] = _attr(value)
    _describe(f)


def write_result(path, result: RunResult, comm=None) -> None:
    """Write ``result`` to ``path`` with the writer ``result.writer`` names.

    Parameters
    ----------
    path : str or Path
    result : RunResult
        Its per-chain datasets (``trace``, ``final_t``) may be
        :class:`PerRank`: each rank gives only its own chains' rows.
    comm : communicator, optional
        Needed for the ``"mpio"`` writer, and for ``"gather"`` on more than
        one rank (rank 0 then collects the rows and writes alone).  Call on
        every rank.

    Raises
    ------
    OutputFileError
        On every rank alike (``collective``): the file system has no room
        for the file (checked before anything is written), or a write
        failed.  Nothing is left behind but the old ``path``, if any.
    """
    path = Path(path)
    datasets, per_chain, root, groups = _layout(result)
    root[DIGEST_ATTR] = _digest_of_result(datasets, per_chain, root, groups, comm)
    size = 1 if comm is None else comm.size
    need = _file_bytes(datasets, per_chain)
    if result.writer == "mpio":
        _shared(comm, lambda: check_space(path, need) if comm.rank == 0 else None)
        _write_mpio(path, comm, datasets, per_chain, root, groups)
        return
    gathered = {}
    for name, rows in per_chain.items():
        if isinstance(rows, PerRank):
            parts = comm.gather(rows.rows, root=0) if size > 1 else [rows.rows]
            if parts is not None:
                merged = {}
                for part in parts:
                    merged.update(part)
                rows = PerRank(rows.shape, merged).full()
        gathered[name] = rows

    def write_on_root():
        if comm is None or comm.rank == 0:
            check_space(path, need)
            _write_gather(path, datasets, gathered, root, groups)
    _shared(comm, write_on_root)


def _shared(comm, fn) -> None:
    """Run ``fn`` (an action of rank 0, or of each rank); its OutputFileError is raised on every rank."""
    error = None
    try:
        fn()
    except OutputFileError as exc:
        error = str(exc)
    if comm is not None and comm.size > 1:
        error = next((e for e in comm.allgather(error) if e), None)
    if error is not None:
        exc = OutputFileError(error)
        exc.collective = True
        raise exc


def _file_bytes(datasets, per_chain) -> int:
    """Bytes the run file will take, about: its arrays, and room for HDF5's metadata and the attributes."""
    arrays = sum(np.asarray(v).nbytes for v in datasets.values())
    rows = sum(8 * int(np.prod(v.shape if isinstance(v, PerRank) else np.shape(v))) for v in per_chain.values())
    return arrays + rows + 4096 * (len(datasets) + len(per_chain)) + 2 ** 18


def _write_gather(path, datasets, per_chain, root, groups):
    with written_new(path, force=True) as tmp:  # the run decided beforehand that it may replace ``path``
        with h5py.File(tmp, "w") as f:
            for name, value in datasets.items():
                f.create_dataset(name, data=value)
            for name, value in per_chain.items():
                f.create_dataset(name, data=value)
            _set_attrs(f, root, groups)


# h5py says "file write failed" as a ValueError when a dataset's allocation meets a full disk.
H5_WRITE_ERRORS = WRITE_ERRORS + (ValueError,)
# How long a rank whose write failed waits for the others to hear of it before it aborts the job
# (they may be stuck inside a collective HDF5 call that it left).
AGREE_SECONDS = 10.0


class _Stranded(Exception):
    """This rank's write failed and the other ranks did not come to hear of it."""


def _any_failure(comm, error):
    """Every rank's ``error`` (None if it had none) agreed on; the first one, or None.

    A failing rank waits at most :data:`AGREE_SECONDS` for the others and
    raises :class:`_Stranded` if they do not arrive.
    """
    flags = np.zeros(comm.size, np.int8)
    request = comm.Iallgather(np.array([error is not None], np.int8), flags)
    if error is None:
        request.Wait()
    else:
        deadline = time.monotonic() + AGREE_SECONDS
        while not request.Test():
            if time.monotonic() > deadline:
                raise _Stranded(error)
            time.sleep(0.01)
    if not flags.any():
        return None
    return next(e for e in comm.allgather(error) if e)


def _write_mpio(path, comm, datasets, per_chain, root, groups):
    """All ranks: structure collectively, in the same order; rank 0 the shared data, each rank its rows.

    Every step is followed by an agreement on whether it failed anywhere,
    so no rank goes on to the next collective call alone: a failure seen
    by all ranks (the usual full disk) is raised on every rank as the same
    collective :class:`OutputFileError`.  A rank that fails inside a
    collective call the others are still in (so they cannot hear of it)
    removes the partial file and raises a rank-local error, on which the
    command line aborts the job.
    """
    reserved = {}
    _shared(comm, lambda: reserved.update(tmp=reserve_partial(path)) if comm.rank == 0 else None)
    tmp = Path(comm.bcast(str(reserved.get("tmp")), root=0))  # one name, unique to rank 0's process
    state = {"file": None}
    handles, chain_sets = {}, {}

    def open_file():
        state["file"] = h5py.File(tmp, "w", driver="mpio", comm=comm)

    def create(name, shape, dtype, table, **kw):
        def action():
            table[name] = state["file"].create_dataset(name, shape=shape, dtype=dtype, **kw)
        return action

    def write_rows():
        if comm.rank == 0:
            for name, value in datasets.items():
                handles[name][...] = value
        for name, rows in per_chain.items():
            for index, value in rows.rows.items():
                chain_sets[name][index] = value

    steps = [open_file]
    steps += [create(name, np.shape(value), np.asarray(value).dtype, handles) for name, value in datasets.items()]
    steps += [create(name, rows.shape, "f8", chain_sets, fillvalue=np.nan) for name, rows in per_chain.items()]
    steps += [lambda: _set_attrs(state["file"], root, groups), write_rows, lambda: state["file"].close()]
    failure = None
    try:
        for action in steps:
            error = None
            try:
                action()
            except H5_WRITE_ERRORS as exc:
                error = write_error_reason(exc)
            failure = _any_failure(comm, error)
            if failure is not None:
                break
    except _Stranded as exc:
        tmp.unlink(missing_ok=True)
        raise OutputFileError(f"{path}: writing failed on rank {comm.rank} ({exc}); nothing was written") from None
    if failure is None:
        _shared(comm, lambda: _publish_or_fail(tmp, path) if comm.rank == 0 else None)
        return
    # The file is left open: after a failed collective write, HDF5's close can wait forever on the
    # other ranks.  The process ends soon (the command line exits without finalizing HDF5).
    if comm.rank == 0:
        tmp.unlink(missing_ok=True)
    exc = OutputFileError(f"{path}: writing failed ({failure}); nothing was written")
    exc.collective = True
    raise exc


def _publish_or_fail(tmp, path):
    try:
        publish(tmp, path, replace=True)
    except WRITE_ERRORS as exc:
        tmp.unlink(missing_ok=True)
        raise OutputFileError(f"{path}: writing failed ({write_error_reason(exc)})") from None


def has_parallel_hdf5() -> bool:
    """True if this h5py was built against parallel HDF5 (the ``mpio`` driver)."""
    return bool(h5py.get_config().mpi)


def identity_text(identity: dict) -> str:
    """Canonical text of a run's identity (scene values and model version)."""
    return json.dumps(identity, sort_keys=True)


def read_status(path) -> dict | None:
    """``stop_reason`` and ``identity`` of an existing run file, or None if it is not one."""
    try:
        if not stat.S_ISREG(Path(path).stat().st_mode):
            return None  # a FIFO or a device is no run file (and opening a FIFO would block)
        with h5py.File(path, "r") as f:
            return {"stop_reason": _plain(f.attrs.get("stop_reason")), "identity": _plain(f.attrs.get("identity"))}
    except (OSError, ValueError):
        return None


def read_result(path) -> RunResult:
    """Read a run file written by :func:`write_result`.

    Raises
    ------
    OutputFileError
        If the file is not readable HDF5, or not an mpiforce run file.
    """
    path = check_regular_input(path, "an mpiforce run file")
    try:
        f = h5py.File(path, "r")
    except (OSError, ValueError) as exc:
        raise OutputFileError(f"{path}: not a readable HDF5 file ({exc.__class__.__name__})") from None
    with f:
        missing = [name for name in _REQUIRED if name not in f] + [f"attribute {key}" for key in ("scene", "version")
                                                                    if key not in f.attrs]
        if missing:
            raise OutputFileError(f"{path}: not an mpiforce run file (no {missing[0]})")
        stored = _plain(f.attrs.get(DIGEST_ATTR))
        try:
            matches = stored is None or _digest_of_file(f) == stored
        except (KeyError, ValueError, TypeError, OSError, RuntimeError) as exc:
            raise OutputFileError(f"{path}: damaged mpiforce run file ({exc.__class__.__name__})") from None
        if not matches:
            raise OutputFileError(f"{path}: damaged mpiforce run file: its contents do not match the digest "
                                  "stored in it (a changed byte); run the scene again")
        try:
            ensembles = {name: _read_ensemble(f, name) for name in ENSEMBLES}
            root = {key: _plain(f.attrs.get(key)) for key in _ROOT_ATTRS}
            warnings = root.pop("warnings")
            network = None
            if "geometry/position" in f:
                network = NetworkGeometry(**{key: f[f"geometry/{key}"][()] for key in
                                             ("position", "radius", "external", "contacts", "supports",
                                              "support_normal", "normal")},
                                          force=_plain(f["geometry/force_label"][()]),
                                          f_bin=f["f_bin"][()] if "f_bin" in f else None)
            result = RunResult(x=f["geometry/x"][()], z=f["geometry/z"][()],
                             recorded=f["geometry/recorded"][()] if "geometry/recorded" in f
                             else np.ones(len(f["geometry/z"]), bool),
                             G=f["response/G"][()], G_err=f["response/G_err"][()], **ensembles,
                             warnings=[] if warnings is None else ([warnings] if isinstance(warnings, str) else
                                                                   list(warnings)), network=network, **root)
        except (KeyError, ValueError, TypeError, OSError, AttributeError, IndexError) as exc:
            raise OutputFileError(f"{path}: damaged or incomplete mpiforce run file ({exc.__class__.__name__}: "
                                  f"{str(exc).splitlines()[0][:200] if str(exc) else ''})") from None
    try:
        problem = _inconsistency(result)
    except (ValueError, TypeError, AttributeError, IndexError) as exc:
        problem = f"{exc.__class__.__name__}"
    if problem:
        raise OutputFileError(f"{path}: not a consistent mpiforce run file ({problem})")
    return result


def _inconsistency(r: RunResult) -> str | None:
    """What makes a read result not one that :func:`write_result` could have written (shapes, types), or None.

    A hand-made or edited file that looks like a run file is refused here,
    with one line, instead of failing somewhere in a report.
    """
    import tomllib
    if np.ndim(r.x) != 2 or 0 in np.shape(r.x):
        return f"geometry/x has shape {np.shape(r.x)}, not (L, M)"
    L, M = np.shape(r.x)
    for name, value, shape in (("geometry/z", r.z, (L,)), ("geometry/recorded", r.recorded, (L,)),
                               ("response/G", r.G, (L, M)), ("response/G_err", r.G_err, (L, M))):
        if np.shape(value) != shape:
            return f"{name} has shape {np.shape(value)}, not {shape}"
    for name, value in (("geometry/x", r.x), ("response/G", r.G), ("response/G_err", r.G_err)):
        if np.asarray(value).dtype.kind not in "fiu":
            return f"{name} is not numeric"
    if np.asarray(r.z).dtype.kind not in "iu" or np.asarray(r.recorded).dtype.kind not in "b":
        return "geometry/z or geometry/recorded has the wrong type"
    for ens_name, ens in r.ensembles.items():
        for key in _ESTIMATES + _DIAGNOSTICS:
            value = getattr(ens, key)
            if value is not None and (np.shape(value) != (L, M) or np.asarray(value).dtype.kind not in "fiu"):
                return f"ensembles/{ens_name}/{key} has shape {np.shape(value)}, not {(L, M)}"
        c = ens.chains
        if c is not None:
            C, B, n = (np.shape(c.batch_mean) + (None, None, None))[:3] if np.ndim(c.batch_mean) == 3 else (0, 0, 0)
            if not C:
                return f"chains/{ens_name}/batch_mean is not (chains, batches, grains)"
            expect = {"sweeps_done": (C,), "batch_size": (C,), "trace_thin": (C,), "trace_draws": (C,),
                      "batch_count": (C, B), "batch_m2": (C, B, n), "recorded_grains": (n,)}
            for key in _CHAIN_TABLES + _PER_CHAIN:
                if np.asarray(getattr(c, key)).dtype.kind not in "fiu":
                    return f"chains/{ens_name}/{key} is not numeric"
            for key, shape in expect.items():
                if np.shape(getattr(c, key)) != shape:
                    return f"chains/{ens_name}/{key} has shape {np.shape(getattr(c, key))}, not {shape}"
            if np.ndim(c.trace) != 3 or np.shape(c.trace)[::2] != (C, n) or np.ndim(c.final_t) != 2 \
                    or np.shape(c.final_t)[0] != C:
                return f"chains/{ens_name}/trace or final_t does not match its {C} chains and {n} grains"
            grains = np.asarray(c.recorded_grains)
            rows = L * M + (len(r.network.force) if r.network is not None else 0)  # a network's forces follow
            if grains.dtype.kind not in "iu" or (grains.size and (grains.min() < 0 or grains.max() >= rows)):
                return f"chains/{ens_name}/recorded_grains are not grains of the {L} x {M} packing"
            if np.asarray(c.trace_draws).dtype.kind not in "iu" or np.any(np.asarray(c.trace_draws) < 0) \
                    or np.any(np.asarray(c.trace_draws) > np.shape(c.trace)[1]):
                return f"chains/{ens_name}/trace_draws do not fit its trace"
    for key, kinds in (("ranks", (int,)), ("segments", (int,)), ("steps", (int,)), ("wall_seconds", (int, float))):
        if isinstance(getattr(r, key), bool) or not isinstance(getattr(r, key), kinds):
            return f"attribute {key} is not a number"
    for key in ("scene", "version", "stop_reason", "baseline"):
        if not isinstance(getattr(r, key), str):
            return f"attribute {key} is not text"
    if not all(isinstance(w, str) for w in r.warnings):
        return "attribute warnings is not text"
    try:
        scene = tomllib.loads(r.scene)
    except (tomllib.TOMLDecodeError, RecursionError):
        return "its scene attribute is not TOML"
    overload = scene.get("load", {}).get("overload") if isinstance(scene.get("load"), dict) else None
    if isinstance(overload, bool) or not isinstance(overload, (int, float)) or not np.isfinite(overload) \
            or overload == 0:
        return "its scene has no [load] overload"
    return None


def _read_ensemble(f, name) -> EnsembleResult:
    g = f[f"ensembles/{name}"]
    values = {key: g[key][()] for key in _ESTIMATES}
    values.update({key: g[key][()] for key in _DIAGNOSTICS + ("mean_f", "mcse_f", "P_f", "P_f_err", "stress", "stress_mcse")
                   if key in g})
    attrs = {k: _plain(v) for k, v in g.attrs.items()}
    info = None
    if "tau_status" in attrs:
        info = SamplingInfo(**{fld.name: attrs[fld.name] for fld in dataclasses.fields(SamplingInfo) if fld.name in attrs})
    chains = None
    if f"chains/{name}" in f:
        c = f[f"chains/{name}"]
        chains = ChainTables(**{key: c[key][()] for key in _CHAIN_TABLES + _PER_CHAIN},
                             radius=c["radius"][()] if "radius" in c else None)
    return EnsembleResult(sampled=bool(attrs.get("sampled")), draws=int(attrs.get("draws", 0)), info=info,
                          chains=chains, **values)


def _plain(v):
    if isinstance(v, bytes):
        return v.decode()
    if isinstance(v, np.ndarray) and v.dtype.kind in "OS":
        return [x.decode() if isinstance(x, bytes) else x for x in v.tolist()]
    if isinstance(v, np.generic):
        return v.item()
    return v
