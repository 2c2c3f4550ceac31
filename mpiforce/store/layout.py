"""The run file's layout (docs/reference.md, "The run file"): the only code that spells its names.

Every dataset's path, units, description and named dimensions, the root
and group attributes, and how a :class:`~mpiforce.store.RunResult` is laid
out into them (:func:`layout`), for the writers
(:mod:`~mpiforce.store.writers`), the reader (:mod:`~mpiforce.store.reader`)
and the digest (:mod:`~mpiforce.store.digest`).  An ensemble's per-grain
datasets are those of :mod:`~mpiforce.store.statistics`.  Other formats
that carry the same quantities ask here for their units and descriptions
(:func:`describe`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import h5py
import numpy as np

from ..ensembles import ENSEMBLES
from .records import PerRank, RunResult
from .statistics import DIAGNOSTICS, ESTIMATES, STATISTICS

_ROOT_ATTRS = ("scene", "identity", "version", "ranks", "wall_seconds", "segments", "steps", "baseline", "writer",
               "estimator", "stop_reason", "warnings", "method")
_ESTIMATES = tuple(s.dataset for s in ESTIMATES)  # every ensemble's
_DIAGNOSTICS = tuple(s.dataset for s in DIAGNOSTICS)  # a sampled ensemble's
_CHAIN_TABLES = ("sweeps_done", "batch_count", "batch_mean", "batch_m2", "batch_size", "trace_thin", "trace_draws",
                 "recorded_grains")
_PER_CHAIN = ("trace", "final_t")
# A network run's per-ensemble datasets beside the statistics (docs/networks.md).
_NETWORK_ESTIMATES = ("mean_f", "mcse_f", "P_f", "P_f_err", "stress", "stress_mcse")
_REQUIRED = ("response/G", "response/G_err", "geometry/x", "geometry/z") + tuple(
    f"ensembles/{name}/{s.dataset}" for name in ENSEMBLES for s in ESTIMATES if s.required)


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
    **{f"/ensembles/*/{s.dataset}": (s.units, s.description, _GRID) for s in STATISTICS},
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


def layout(result: RunResult) -> Contents:
    """What :func:`~mpiforce.store.write_result` writes of ``result``, by its paths in the file."""
    datasets = {"/geometry/x": result.x, "/geometry/x_order": result.x_order, "/geometry/z": result.z,
                "/geometry/recorded": result.recorded, "/response/G": result.G, "/response/G_err": result.G_err,
                **_scales(result)}
    per_chain, groups = {}, {}
    for name, ens in result.ensembles.items():
        g = f"/ensembles/{name}"
        for key in _ESTIMATES:
            if getattr(ens, key) is not None:  # a statistic added later is None in a result read from an older file
                datasets[f"{g}/{key}"] = getattr(ens, key)
        for key in _NETWORK_ESTIMATES:
            if getattr(ens, key) is not None:
                datasets[f"{g}/{key}"] = getattr(ens, key)
        attrs = {"sampled": ens.sampled, "draws": ens.draws}
        if ens.chains is not None:
            for key in _DIAGNOSTICS:
                if getattr(ens, key) is not None:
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
    return Contents(datasets, per_chain, root, groups)

@dataclass
class Contents:
    """A run file's contents by path, ready for a writer.

    Attributes
    ----------
    datasets : dict
        ``{path: array}`` of every dataset but the per-chain ones.
    per_chain : dict
        ``{path: ndarray or PerRank}`` of the per-chain datasets (``trace``,
        ``final_t``): a :class:`~mpiforce.store.PerRank` holds this rank's rows only.
    root : dict
        Root attributes.
    groups : dict
        ``{group path: attributes}``.
    """

    datasets: dict
    per_chain: dict
    root: dict
    groups: dict

    def nbytes(self) -> int:
        """Bytes the run file will take, about: its arrays, and room for HDF5's metadata and the attributes."""
        arrays = sum(np.asarray(v).nbytes for v in self.datasets.values())
        rows = sum(8 * int(np.prod(v.shape if isinstance(v, PerRank) else np.shape(v)))
                   for v in self.per_chain.values())
        return arrays + rows + 4096 * (len(self.datasets) + len(self.per_chain)) + 2 ** 18


# Where a RunResult's fields (and an ensemble's, with its name) are stored, for other formats' descriptions.
_FIELDS = {"G": "/response/G", "G_err": "/response/G_err", "x": "/geometry/x", "z": "/z", "j": "/j"}
_ENSEMBLE_FIELDS = {**{s.dataset: "/ensembles/{}/" + s.dataset for s in STATISTICS}, "trace": "/chains/{}/trace",
                    "final_t": "/chains/{}/final_t"}


def dataset_path(field: str, ensemble: str | None = None) -> str:
    """The path of the dataset that holds a result's ``field`` (``"G"``; ``"mcse_W"``, ``"trace"`` of ``ensemble``)."""
    if ensemble is None:
        return _FIELDS[field]
    if ensemble not in ENSEMBLES:
        raise KeyError(ensemble)
    return _ENSEMBLE_FIELDS[field].format(ensemble)


def describe(field: str, ensemble: str | None = None) -> tuple:
    """``(units, description, dimension names)`` of the dataset holding ``field`` (see :func:`dataset_path`)."""
    return describe_dataset(dataset_path(field, ensemble))


def _attr(value):
    """A list of strings stays one, even when empty (h5py would store [] as float64)."""
    if isinstance(value, (list, tuple)):
        return np.array([str(v) for v in value], dtype=h5py.string_dtype())
    return value


def set_attrs(f, root, groups):
    """Root and group attributes, then every dataset's units, description and dimensions (:func:`_describe`)."""
    for key, value in root.items():
        f.attrs[key] = _attr(value)
    for group, items in groups.items():
        for key, value in items.items():
            f[group].attrs[key] = _attr(value)
    _describe(f)


def plain(v):
    """An attribute's value as Python data (text as ``str``, arrays of text as lists)."""
    if isinstance(v, bytes):
        return v.decode()
    if isinstance(v, np.ndarray) and v.dtype.kind in "OS":
        return [x.decode() if isinstance(x, bytes) else x for x in v.tolist()]
    if isinstance(v, np.generic):
        return v.item()
    return v
