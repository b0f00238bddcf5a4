"""Plots of a calibration (the inverse tables as heat maps, like the paper's Fig. 5, and the
forward dP(t_on) curves) and of a board's telemetry (host.board samples).  matplotlib is an
optional extra (requirements-plots.txt)."""

from pathlib import Path

import numpy as np

from shared.valves import CHARGE


def _pyplot():
    try:
        import matplotlib
    except ImportError:
        raise SystemExit("error: plots need matplotlib (pip install -r requirements-plots.txt)") from None
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def lut_grids(lut):
    """(name, rows kPa, errors kPa, on-time ms grid, dead zone kPa) for each table of a Lut."""
    out = []
    for name, t in (("inflation", lut.infl), ("deflation", lut.defl)):
        rows = (t.p0_pa + t.dp_pa * np.arange(t.np)) / 1000.0
        errs = np.array([t.error_pa(j) for j in range(t.ne)]) / 1000.0
        grid = np.array([[t.cell(i, j) for j in range(t.ne)] for i in range(t.np)]) * lut.unit_us / 1000.0
        dz = np.array([t.dead_zone(i) for i in range(t.np)]) / 1000.0
        grid = np.where(errs[None, :] < dz[:, None], np.nan, grid)
        out.append((name, rows, errs, grid, dz))
    return out


def plot_lut(lut, path, title=""):
    """Heat maps of both inverse tables: on-time over (error, initial pressure), dead zone blank."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for ax, (name, rows, errs, grid, dz) in zip(axes, lut_grids(lut)):
        mesh = ax.pcolormesh(errs, rows, grid, shading="nearest", cmap="viridis")
        ax.plot(np.minimum(dz, errs[-1]), rows, "w--", lw=1.2, label="dead zone")
        ax.set_xlabel("pressure error |e| (kPa)")
        ax.set_ylabel("initial pressure (kPa)")
        ax.set_title(f"{name} table")
        fig.colorbar(mesh, ax=ax, label="on-time (ms)")
        ax.legend(loc="lower right", fontsize=8)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_forward(tables, path, title=""):
    """Settled |dP| against on-time, one curve per pressure row (the calibration's raw shape)."""
    plt = _pyplot()
    from host.invert import rows_pa

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    rows = rows_pa() / 1000.0
    for ax, t in zip(axes, tables):
        for g, p in enumerate(rows):
            ok = ~np.isnan(t.forward_pa[g])
            if ok.any():
                ax.plot(t.on_times_us[ok] / 1000.0, t.forward_pa[g, ok] / 1000.0, ".-", lw=1,
                        color=plt.cm.plasma(g / max(1, len(rows) - 1)), label=f"{p:.0f} kPa")
        ax.set_xscale("log")
        ax.set_xlabel("on-time (ms)")
        ax.set_ylabel("settled |dP| (kPa)")
        ax.set_title("inflation" if t.valve == CHARGE else "deflation")
        ax.grid(alpha=0.3)
    axes[1].legend(fontsize=7, ncol=2, title="initial pressure")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_calibration(lut, tables, out_dir, title=""):
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    plot_lut(lut, out / "lut.png", title)
    plot_forward(tables, out / "forward.png", title)
    return [out / "lut.png", out / "forward.png"]


def draw_samples(axes, samples, phases=()):
    """Pressure and reference per channel on one axis each, valve openings marked (a charge as
    ^, a discharge as v, at the pressure where it opened), phases (label, t0_s, t1_s) shaded."""
    if not samples:
        return
    t0 = samples[0].t_s
    t = np.array([s.t_s for s in samples]) - t0
    for k, ax in enumerate(axes):
        ax.clear()
        p = np.array([s.kpa[k] for s in samples])
        v = np.array([s.valves[k] for s in samples])
        ax.plot(t, [s.ref_kpa[k] for s in samples], "k--", lw=1, label="reference")
        ax.plot(t, p, lw=1.3, label="pressure")
        opened = np.flatnonzero((v != 0) & (np.concatenate(([0], v[:-1])) != v))
        for bits, marker, color, name in ((1, "^", "tab:red", "charge"), (2, "v", "tab:blue", "discharge")):
            at = opened[v[opened] == bits]
            if len(at):
                ax.plot(t[at], p[at], marker, color=color, ms=5, ls="none", label=f"{name} opens ({len(at)})")
        for label, a, b in phases:
            ax.axvspan(a - t0, b - t0, alpha=0.08, color="tab:green" if label == "hold" else "tab:gray")
            ax.text((a + b) / 2 - t0, ax.get_ylim()[1], label, ha="center", va="top", fontsize=8)
        ax.set_ylabel(f"ch{k} kPa")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper right")
    axes[-1].set_xlabel("board time (s)")


def plot_samples(samples, path, title="", phases=()):
    """A saved plot of board telemetry: one panel per channel (see draw_samples)."""
    plt = _pyplot()
    n = len(samples[0].kpa)
    fig, axes = plt.subplots(n, 1, figsize=(9, 2.2 + 1.8 * n), sharex=True, squeeze=False)
    draw_samples(list(axes[:, 0]), samples, phases)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
