"""Issue 20, item 6: the tensorial stress response of the hexagonal packing, against elasticity and a two-peak closure.

Usage: .venv/bin/python studies/paper/elasticity/tensor.py RUN.h5 [RUN.h5 ...] [--widths 1.5 2] [--out DIR]

For each hexagonal run (periodic sides, one lateral sum per layer, pegs; the reference exact by symmetry):

- the mean contact forces of the loaded ensemble from the run's mean ``W``
  (:class:`mpiforce.analysis.stress.ForcesFromW`: exact, every force above the bottom layer), minus the
  uniform state (the reference's exact mean), give every grain's stress response per unit overload,
  ``d sigma_ab = (<sigma_ab>_F - <sigma_ab>_0) / F`` (Love-Weber grain stress,
  :func:`~mpiforce.analysis.stress.grain_stress`); its error is the batch jackknife of the run;
- **the bulk condition** of isotropic elasticity, ``lap(d sigma_xx + d sigma_zz) = 0``: the Laplacian of
  the trace coarse-grained with a Gaussian of width ``w`` (``--widths``, grain spacings;
  :func:`~mpiforce.analysis.stress.smoothed_laplacian`), at centres on the axis and off it where the
  Gaussian lies within the determined layers (3 w from the top cut and from the deepest layer), beside
  the Laplacian of ``d sigma_zz`` alone.  ``R = sum lap(tr)^2 / sum lap(zz)^2`` over the centres is 0 for
  an elastic body and ``(4/3)^2 = 1.78`` for the two-peak (hyperbolic) closure ``d sigma_xx = d sigma_zz / 3``
  along the lattice lines;
- **the ratios** ``d sigma_xx : d sigma_xz : d sigma_zz``, per depth with ``s / H <= 1/2``, in two windows of
  ``u = x / ((z - 1) h)`` (from the loaded grain's centre; the lattice lines are at ``u = +-1/sqrt(3)``):
  near the axis (``|u| <= 0.3``) and outside the lines (``0.8 <= |u| <= 1.5``), ``A_xx = sum d sigma_xx / sum
  d sigma_zz`` and ``A_xz = sum sign(x) d sigma_xz / sum d sigma_zz``, beside their "radial" values
  ``sum u^2 d sigma_zz / sum d sigma_zz`` and ``sum |u| d sigma_zz / sum d sigma_zz``.  Flamant's half-plane
  has ``u^2 : u : 1`` (stress along the rays from the source); the two-peak (hyperbolic) closure keeps
  ``1/3 : 1/sqrt(3) : 1`` wherever it spreads the peaks.  Note that **the lattice-line response is radial
  too** (its two rays lie at ``u = +-1/sqrt(3)``, where ``u^2 = 1/3``): ``u^2 : u : 1`` tells rays from the
  source from a closure that broadens its peaks, not elasticity from ballistic lines; the bulk condition
  does that (a radial field ``f(theta) / r`` has a harmonic trace only for ``f ~ cos(theta)``, Flamant's);

each beside three models evaluated on the same grains and read the same way: the periodic elastic slab
of the run's width and thickness (rough base, ``nu_2d = 1/3``; :mod:`mpiforce.analysis.elastic_slab`),
Flamant's half-plane, and the lattice-line response (the polytope's interior point ``t0``, where the
overload runs down the two lattice lines: the two-peak closure on this lattice).  Writes ``tensor.md``
and ``tensor.png``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from mpiforce.analysis.elastic_slab import flamant_stress, periodic_slab_stress
from mpiforce.analysis.stress import ForcesFromW, grain_depths, grain_stress, smoothed_laplacian, uniform_forces
from mpiforce.harness import RunFile, pyplot, save_figure, write_table
from mpiforce.model.load import Load

HERE = Path(__file__).resolve().parent
NU2 = 1.0 / 3.0
Z_MIN = 3


class Tensor:
    """The stress response of one run and of its three models on the same grains."""

    def __init__(self, r: RunFile, width: float):
        self.r, self.width = r, width
        pk = r.packing
        scene = r.scene
        p = float(scene["load"].get("pressure", 1.0))
        if r.result.baseline != "exact-symmetry" and r.result.reference.chains is not None:
            raise SystemExit(f"{r.path}: the reference ensemble was sampled; this script wants the exact baseline")
        self.P = pk.polytope(Load(r.F, p))
        R = pk.polytope(Load(0.0, p))
        self.fw = ForcesFromW(self.P)
        self.f_ref = uniform_forces(R)
        self.W_ref = np.asarray(r.result.reference.mean_W, dtype=float)
        self.L, self.M = r.G.shape
        self.top = np.zeros(self.M)
        self.top[np.argmin(np.abs(r.x[0]))] = 1.0
        h = pk.layer_spacing
        self.h, self.H = h, self.L * h
        self.x = r.x
        self.s = np.broadcast_to(grain_depths(self.L, h)[:, None], r.x.shape)
        deepest = self.L - 2  # the deepest layer whose grains' stresses are determined (0-based)
        zc = np.arange(3 * width, self.s[deepest, 0] - 3 * width + 1e-9, h)
        xc = np.arange(-4.0, 4.01, 1.0)
        self.centres = np.array([(xx, zz) for zz in zc for xx in xc])
        self.depths = np.array([z for z in range(Z_MIN, self.L) if (z - 1) / self.L <= 0.5])

    # -- the fields ---------------------------------------------------------------------------------------
    def run_stress(self, G):
        """``d sigma`` per unit ``F`` from a ``G`` (the run's or a jackknife replicate's), shape (3, L, M)."""
        W = self.W_ref + self.r.F * G
        f = self.fw(W)
        return grain_stress((f - self.f_ref) / self.r.F, top=self.top)

    def slab_stress(self):
        out = np.zeros((3, self.L, self.M))
        for i in range(self.L):
            xx, xz, zz = periodic_slab_stress(self.x[i], [self.s[i, 0]], self.H, self.M, NU2, "rough")
            out[:, i] = xx[0], xz[0], zz[0]
        return out

    def flamant(self):
        return np.array(flamant_stress(self.x, self.s))

    def lines(self):
        return grain_stress((uniform_forces(self.P) - self.f_ref) / self.r.F, top=self.top)

    # -- the statistics -----------------------------------------------------------------------------------
    def laplacians(self, sig):
        tr = sig[0] + sig[2]
        lt = smoothed_laplacian(tr, self.x, self.s, self.centres, self.width, period=self.M)
        lz = smoothed_laplacian(sig[2], self.x, self.s, self.centres, self.width, period=self.M)
        return lt, lz

    def ratios(self, sig):
        """Per depth in ``self.depths`` and window (inner, outer): ``A_xx``, its radial value, ``A_xz``, its radial value.

        ``u = x / ((z - 1) h)``, from the loaded grain's centre (the lattice lines are at ``u = +-1/sqrt(3)``);
        windows ``|u| <= 0.3`` (inner) and ``0.8 <= |u| <= 1.5`` (outer).  ``A_xx = sum d sigma_xx / sum d sigma_zz``,
        ``A_xz = sum sign(x) d sigma_xz / sum d sigma_zz``; the radial values are what a stress along the rays
        from the source (``d sigma ~ r r``, Flamant's or the lattice lines') gives with this ``d sigma_zz``:
        ``sum u^2 d sigma_zz / sum d sigma_zz`` and ``sum |u| d sigma_zz / sum d sigma_zz``.

        Returns
        -------
        ndarray, shape (2, 4, n_depths)
        """
        out = np.full((2, 4, len(self.depths)), np.nan)
        for q, z in enumerate(self.depths):
            i = z - 1
            x = self.x[i]
            u = x / ((z - 1) * self.h)
            for w, win in enumerate((np.abs(u) <= 0.3, (np.abs(u) >= 0.8) & (np.abs(u) <= 1.5))):
                zz = np.nansum(sig[2, i][win])
                if not np.any(win) or zz == 0:
                    continue
                out[w, 0, q] = np.nansum(sig[0, i][win]) / zz
                out[w, 1, q] = np.nansum(u[win] ** 2 * sig[2, i][win]) / zz
                out[w, 2, q] = np.nansum(np.sign(x[win]) * sig[1, i][win]) / zz
                out[w, 3, q] = np.nansum(np.abs(u[win]) * sig[2, i][win]) / zz
        return out

    def statistics(self, sig):
        """One flat vector: lap(tr), lap(zz) at every centre, R, then the ratios (3 x depths)."""
        lt, lz = self.laplacians(sig)
        R = np.sum(lt ** 2) / np.sum(lz ** 2)
        return np.concatenate([lt, lz, [R], self.ratios(sig).ravel()])

    def unpack(self, v):
        n = len(self.centres)
        return v[:n], v[n:2 * n], v[2 * n], v[2 * n + 1:].reshape(2, 4, -1)


def describe(r) -> str:
    return f"hexagonal L = {r.L}, F = {r.F:g}, k = {r.scene['packing'].get('lateral', 1.0):g}, layer sums"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("runs", nargs="+")
    ap.add_argument("--widths", type=float, nargs="+", default=[1.5, 2.0],
                    help="coarse-graining widths of the bulk test; the figure uses the first")
    ap.add_argument("--out", default=str(HERE))
    args = ap.parse_args()
    out = Path(args.out)
    lines = ["# The tensorial stress response of the hexagonal packing (issue 20, item 6)", "",
             "Per unit overload, from the mean contact forces (every force above the bottom layer follows exactly "
             "from the mean W); errors: batch jackknife over each run's Welford batches. Models on the same grains: "
             "the periodic elastic slab (rough base, nu_2d = 1/3, the run's width M and thickness H = L h), "
             "Flamant's half-plane, and the lattice-line response (t0: the two-peak closure).", "",
             "## The bulk condition lap(d sigma_xx + d sigma_zz) = 0 (Gaussian coarse-graining of width w)",
             "",
             "Centres: x = -4 .. 4, every layer spacing in depth, the Gaussian within the determined layers. "
             "R = sum lap(tr)^2 / sum lap(zz)^2 over the centres (elastic: 0; two-peak closure: 16/9 = 1.78); "
             "R0: the same with each sum's noise (sum of squared jackknife errors) taken off, since noise alone "
             "makes R positive. "
             "chi^2 / n: of lap(tr) against 0 in units of its jackknife error (the centres are correlated: "
             "indicative).", "",
             "| run | scene | chains x sweeps | worst R-hat / min bulk ESS | w | centres (depths) | R (run) | R0 (run) | "
             "R (slab) | R (Flamant) | R (lattice lines) | chi^2 / n of lap(tr) | chi^2 / n of lap(zz) |",
             "|" + "---|" * 13]
    ratio_lines = ["", "## The ratios d sigma_xx : d sigma_xz : d sigma_zz at s/H <= 1/2", "",
                   "u = x / ((z - 1) h), from the loaded grain's centre (the lattice lines at u = +-0.577). Windows: "
                   "inner |u| <= 0.3, outer 0.8 <= |u| <= 1.5. A_xx = sum d sigma_xx / sum d sigma_zz, A_xz = sum "
                   "sign(x) d sigma_xz / sum d sigma_zz over the window; 'radial' = sum u^2 d sigma_zz / sum d sigma_zz "
                   "and sum |u| d sigma_zz / sum d sigma_zz, what a stress along the rays from the source (u^2 : u : 1, "
                   "Flamant's or the lattice lines') gives with the same d sigma_zz. The two-peak (hyperbolic) "
                   "closure keeps A_xx = 1/3 and A_xz = 0.577 in every window. Model columns: slab / Flamant.", "",
                   "| run | z | s/H | inner A_xx (radial) | slab / Flamant | inner A_xz (radial) | slab / Flamant | "
                   "outer A_xx (radial) | slab / Flamant | outer A_xz (radial) | slab / Flamant |",
                   "|" + "---|" * 11]
    plt = pyplot()
    paths = args.runs
    fig, axes = plt.subplots(len(paths), 3, figsize=(14, 3.8 * len(paths)), squeeze=False)
    for row, path in zip(axes, paths):
        r = RunFile(path)
        for width in args.widths:
            T = Tensor(r, width)
            value, err = r.jackknife(lambda G: T.statistics(T.run_stress(G)))
            lt, lz, R, rat = T.unpack(value)
            elt, elz, R_err, erat = T.unpack(err)
            models = {"slab": T.slab_stress(), "flamant": T.flamant(), "lines": T.lines()}
            mstat = {k: T.unpack(T.statistics(v)) for k, v in models.items()}
            ok = np.isfinite(lt) & (elt > 0)
            chi_t = float(np.mean((lt[ok] / elt[ok]) ** 2))
            chi_z = float(np.mean((lz[ok] / elz[ok]) ** 2))
            R0 = float((np.sum(lt ** 2) - np.sum(elt ** 2)) / (np.sum(lz ** 2) - np.sum(elz ** 2)))
            zc = np.unique(T.centres[:, 1])
            lines.append(f"| {r.path.stem} | {describe(r)} | {r.precision} | {r.convergence} | {width:g} | "
                         f"{len(T.centres)} ({zc.min():.1f}-{zc.max():.1f}) | {R:.3f} +- {R_err:.3f} | {R0:.3f} | "
                         f"{mstat['slab'][2]:.4f} | {mstat['flamant'][2]:.4f} | {mstat['lines'][2]:.3f} | "
                         f"{chi_t:.2f} | {chi_z:.2f} |")
            print(lines[-1], flush=True)
            if width == args.widths[0]:
                first = (T, lt, lz, elt, elz, rat, erat, models, mstat)
        T, lt, lz, elt, elz, rat, erat, models, mstat = first
        for q, z in enumerate(T.depths):
            ms = {k: v[3][..., q] for k, v in mstat.items()}
            cells = []
            for w in range(2):
                for c in (0, 2):
                    if not np.isfinite(rat[w, c, q]):
                        cells += ["-", "-"]
                        continue
                    cells.append(f"{rat[w, c, q]:.3f} +- {erat[w, c, q]:.3f} ({rat[w, c + 1, q]:.3f})")
                    cells.append(f"{ms['slab'][w, c]:.3f} / {ms['flamant'][w, c]:.3f}")
            ratio_lines.append(f"| {r.path.stem} | {z} | {(z - 1) / r.L:.2f} | " + " | ".join(cells) + " |")
        # Figure: the ratios against u at a few depths, and the Laplacians on the axis.
        sig, sig_err = r.jackknife(lambda G: T.run_stress(G))
        slab = models["slab"]
        for zpick in T.depths[::max(1, len(T.depths) // 3)][:3]:
            i = zpick - 1
            x = T.x[i]
            order = np.argsort(x)
            u = x[order] / ((zpick - 1) * T.h)
            keep = np.abs(u) <= 1.5
            for ax, c in ((row[0], 0), (row[1], 1)):
                ratio = sig[c, i][order] / sig[2, i][order]
                rerr = np.abs(ratio) * np.hypot(sig_err[c, i][order] / np.abs(sig[c, i][order]),
                                                sig_err[2, i][order] / np.abs(sig[2, i][order]))
                line = ax.errorbar(u[keep], ratio[keep], yerr=rerr[keep], fmt="o", ms=2.5, lw=0.6,
                                   label=f"z = {zpick} (s/H = {(zpick - 1) / r.L:.2f})")[0]
                ax.plot(u[keep], (slab[c, i][order] / slab[2, i][order])[keep], "-", lw=0.9,
                        color=line.get_color())
        uu = np.linspace(-1.5, 1.5, 100)
        row[0].plot(uu, uu ** 2, "k--", lw=1, label="Flamant: u^2")
        row[0].axhline(1 / 3, color="grey", ls=":", label="two-peak closure: 1/3")
        row[0].set_ylim(-0.5, 2.0)
        row[0].set_ylabel("d sigma_xx / d sigma_zz")
        row[1].plot(uu, uu, "k--", lw=1, label="Flamant: u")
        row[1].plot(uu, np.sign(uu) / np.sqrt(3), color="grey", ls=":", label="two-peak closure: +-1/sqrt(3)")
        row[1].set_ylim(-1.5, 1.5)
        row[1].set_ylabel("d sigma_xz / d sigma_zz")
        for ax in row[:2]:
            ax.set_xlabel("u = x / ((z - 1) h) (lines: the periodic slab, rough)")
            ax.legend(fontsize=6)
            ax.set_title(describe(r), fontsize=8)
        on_axis = np.isclose(T.centres[:, 0], 0.0)
        zc = T.centres[on_axis, 1]
        row[2].errorbar(zc, lt[on_axis], yerr=elt[on_axis], fmt="o-", ms=3, lw=0.8, label="lap(tr), run")
        row[2].errorbar(zc, lz[on_axis], yerr=elz[on_axis], fmt="s-", ms=3, lw=0.8, label="lap(zz), run")
        row[2].plot(zc, mstat["slab"][0][on_axis], "C0--", lw=0.8, label="lap(tr), slab")
        row[2].plot(zc, mstat["slab"][1][on_axis], "C1--", lw=0.8, label="lap(zz), slab")
        row[2].plot(zc, mstat["lines"][0][on_axis], "C0:", lw=0.8, label="lap(tr), lattice lines")
        row[2].axhline(0, color="k", lw=0.5)
        row[2].set_xlabel("depth of the centre (x = 0), grain spacings")
        row[2].set_ylabel(f"Laplacian, coarse-grained (w = {args.widths[0]:g})")
        row[2].legend(fontsize=6)
    save_figure(fig, out / "tensor")
    write_table(out / "tensor", lines + ratio_lines)
    print("\n".join(lines + ratio_lines))


if __name__ == "__main__":
    main()
