"""The plots of a run: its outputs along the load path, and a dynamic run's energy balance (PNG)."""
from __future__ import annotations

from fenics_fibershell.run import postprocess


def _time_axis(result) -> str:
    if result["scene"]["solver"].get("relaxation"):
        return "fictitious time tau (load ramped over [0, 1])"
    return "time t" if result["energies"] else "load parameter t"


def plot_load_curves(result, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    series = result["series"]
    names = [k for k in series if k != "t"]
    fig, axes = plt.subplots(1, max(1, len(names)), figsize=(4.2 * max(1, len(names)), 3.6), squeeze=False)
    for ax, name in zip(axes[0], names):
        ax.plot(series["t"], series[name], "o-", ms=3)
        ax.set_xlabel(_time_axis(result))
        ax.set_title(name)
        ax.grid(alpha=0.3)
    fig.suptitle(result["scene"]["title"], fontsize=10)
    fig.tight_layout()
    postprocess.save_figure_atomic(fig, path)
    plt.close(fig)


def plot_energies(result, path):
    """The energies of a dynamic run against time, and their balance's drift."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    e = result["energies"]
    fig, (ax, drift) = plt.subplots(1, 2, figsize=(10, 3.8))
    for key, label in (("kinetic", "kinetic T"), ("strain", "strain U"), ("external_work", "external work"),
                       ("support_work", "support work"), ("damping_dissipation", "damping dissipation"),
                       ("total", "T + U - W_ext - W_supports + D")):
        if any(e[key]):
            ax.plot(e["t"], e[key], "-", lw=2 if key == "total" else 1, label=label)
    ax.set_xlabel(_time_axis(result))
    ax.set_ylabel("energy")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    scale = max(abs(v) for v in e["total"]) or 1.0
    drift.plot(e["t"], [(v - e["total"][0]) / scale for v in e["total"]], "k-")
    drift.set_xlabel(_time_axis(result))
    drift.set_ylabel("(E(t) - E(0)) / max |E|")
    drift.grid(alpha=0.3)
    fig.suptitle(result["scene"]["title"], fontsize=10)
    fig.tight_layout()
    postprocess.save_figure_atomic(fig, path)
    plt.close(fig)



def plot_formed_part(ax, xi, x, values, norm, title):
    """The formed sheet in 3-D on the axes ``ax`` (``projection="3d"``), each facet
    coloured by the mean of ``values`` at its corners under ``norm`` (viridis).

    ``xi`` (n, 2) are sample points of the flat quarter ``x, y >= 0``, ``x`` (n, 3) their
    current positions: the quarter is mirrored about the symmetry planes ``x = 0``
    and ``y = 0`` into the whole sheet, triangulated in the flat blank, and shown
    as the formed part, ``z`` upwards (the punch comes down along ``-z``)."""
    import numpy as np
    from matplotlib import cm, tri
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection
    mirrors = [np.array(s, float) for s in ((1, 1, 1), (-1, 1, 1), (1, -1, 1), (-1, -1, 1))]
    xi = np.concatenate([xi * s[:2] for s in mirrors])
    x = np.concatenate([x * s for s in mirrors]) * np.array([1.0, 1.0, -1.0])
    values = np.concatenate([values] * len(mirrors))
    facets = tri.Triangulation(xi[:, 0], xi[:, 1]).triangles
    ax.add_collection3d(Poly3DCollection(x[facets], facecolors=cm.viridis(norm(values[facets].mean(axis=1))),
                                         edgecolor="none", linewidth=0.0, antialiased=False))
    for axis, (lo, hi) in zip("xyz", zip(x.min(axis=0), x.max(axis=0))):
        getattr(ax, f"set_{axis}lim")(lo, hi)
    ax.view_init(elev=30, azim=-60)
    ax.set_box_aspect(tuple(np.ptp(x, axis=0)))           # true proportions
    ax.set_title(title)
    ax.set_axis_off()
