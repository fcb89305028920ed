"""PNG figures of a run (matplotlib, Agg): ``manduca plot RUN_DIR`` and the demo report.

- ``matrices.png``: Tx, Ty, Tθ heatmaps with mean ± 95% half-width, laid out like
  the paper's Table I (rows = from, columns = to, dec2bin order);
- ``state_graph.png``: the complete state digraph with the chosen gaits drawn on it;
- ``trajectories.png``: each executed gait, x against y, with the heading per cycle;
- ``desired_residual.png``: desired against residual motion per cycle, measured and
  predicted (the paper's Fig. TranslationPlot / RotationPlot);
- ``convergence.png``: 95% interval half-width of the estimates against rounds;
- ``navigate.png`` (a ``manduca navigate`` run, or ``--plot``): the obstacles, the first
  plan's path, every replan from where it started, the executed track and footprints.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from host.learning.estimates import Estimates  # noqa: E402

_AX = {"Tx": ("T$_x$", "mm"), "Ty": ("T$_y$", "mm"), "Ttheta": (r"T$_\theta$", "deg")}
_COLORS = ["#d62728", "#1f77b4", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b"]
DESIRED = {"translate+x": ("x", 1), "translate-x": ("x", -1), "translate+y": ("y", 1),
           "translate-y": ("y", -1), "rotate+": ("theta", 1), "rotate-": ("theta", -1)}


def plot_matrices(rewards: Any, path: Path) -> Path:
    ci = (rewards.meta or {}).get("ci95") or {}
    k = rewards.K
    fig, axes = plt.subplots(1, 3, figsize=(4.2 * 3, 4.4), constrained_layout=True)
    for ax, key in zip(axes, ("Tx", "Ty", "Ttheta"), strict=True):
        m = rewards.T[key]
        lim = max(float(np.max(np.abs(m))), 1e-9)
        im = ax.imshow(m, cmap="RdBu_r", vmin=-lim, vmax=lim)
        dig = 1 if lim >= 2 else 2 if lim >= 0.2 else 3  # small axes keep their digits
        for i in range(k):
            for j in range(k):
                h = ci.get(key, [[None] * k] * k)[i][j] if ci else None
                txt = f"{m[i, j]:+.{dig}f}" + (f"\n±{h:.{dig}f}" if h is not None else "")
                if i == j:
                    txt = "·"
                dark = abs(m[i, j]) > 0.6 * lim
                ax.text(j, i, txt, ha="center", va="center", fontsize=9 if k <= 4 else 6,
                        color="white" if dark else "black")
        name, unit = _AX[key]
        ax.set_title(f"{name} ({unit})")
        ax.set_xticks(range(k), rewards.states)
        ax.set_yticks(range(k), rewards.states)
        ax.set_xlabel("to state")
        ax.set_ylabel("from state")
        fig.colorbar(im, ax=ax, shrink=0.75)
    n = rewards.n
    sub = ""
    if n is not None:
        lo, hi = int(n[~np.eye(k, dtype=bool)].min()), int(n.max())
        sub = f"   n = {lo if lo == hi else f'{lo}..{hi}'} trials per transition"
    fig.suptitle(f"learned transition rewards, mean ± 95% interval  {sub}")
    return _save(fig, path)


def _node_positions(states: list[str]) -> dict[str, tuple[float, float]]:
    if len(states) == 4:  # a square, as the paper draws the 2-mechanism graph
        return {"00": (0, 1), "01": (1, 1), "11": (1, 0), "10": (0, 0)}
    return {s: (math.cos(2 * math.pi * i / len(states)), math.sin(2 * math.pi * i / len(states)))
            for i, s in enumerate(states)}


def plot_state_graph(states: list[str], gaits: dict[str, list[str]], path: Path) -> Path:
    import networkx as nx
    from matplotlib.lines import Line2D

    g = nx.complete_graph(states, create_using=nx.DiGraph)
    pos = _node_positions(states)
    fig, ax = plt.subplots(figsize=(6.4, 5.6), constrained_layout=True)
    nx.draw_networkx_edges(g, pos, ax=ax, edge_color="#cccccc", arrows=True, arrowsize=10,
                           connectionstyle="arc3,rad=0.08", node_size=1500)
    handles = []
    for n, (task, cyc) in enumerate(gaits.items()):
        color = _COLORS[n % len(_COLORS)]
        if not cyc:
            handles.append(Line2D([], [], color=color, lw=3, ls=":",
                                  label=f"{task}: no gait beats standing still"))
            continue
        edges = list(zip(cyc, cyc[1:] + cyc[:1], strict=True))
        nx.draw_networkx_edges(g, pos, edgelist=edges, ax=ax, edge_color=color, width=3.0,
                               arrows=True, arrowsize=22, node_size=1500,
                               connectionstyle=f"arc3,rad={0.08 + 0.1 * n}")
        handles.append(Line2D([], [], color=color, lw=3, label=f"{task}: "
                              + " → ".join([*cyc, cyc[0]])))
    nx.draw_networkx_nodes(g, pos, ax=ax, node_color="#fff6d5", edgecolors="black",
                           node_size=1500)
    nx.draw_networkx_labels(g, pos, ax=ax, font_size=13, font_family="monospace")
    ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.02), frameon=False)
    ax.set_title("state graph (state = behaviour of mechanism 1 rear, 2 front) and chosen gaits")
    ax.margins(0.15)
    ax.axis("off")
    return _save(fig, path)


def plot_trajectories(runs: dict[str, dict[str, Any]], path: Path) -> Path:
    n = max(len(runs), 1)
    fig, axes = plt.subplots(1, n, figsize=(4.6 * n, 4.6), constrained_layout=True,
                             squeeze=False)
    for ax, (label, r) in zip(axes[0], runs.items(), strict=False):
        p = np.asarray(r["poses"], dtype=float)
        ax.plot(p[:, 0], p[:, 1], "-o", ms=3, color="#1f77b4", label="centre per cycle")
        span = max(float(np.ptp(p[:, 0])), float(np.ptp(p[:, 1])), 10.0)
        L = 0.08 * span
        th = np.radians(p[:, 2])
        ax.quiver(p[:, 0], p[:, 1], L * np.cos(th), L * np.sin(th), angles="xy",
                  scale_units="xy", scale=1, color="#d62728", width=0.006, label="heading")
        ax.plot(p[0, 0], p[0, 1], "ks", ms=6, label="start")
        ax.margins(0.12)
        ax.set_aspect("equal", adjustable="datalim")
        from matplotlib.ticker import MaxNLocator

        ax.xaxis.set_major_locator(MaxNLocator(5))
        ax.yaxis.set_major_locator(MaxNLocator(6))
        ax.set_xlabel("x (mm, world)")
        ax.set_ylabel("y (mm, world)")
        ax.set_title(f"{label}\n{_cycle(r['states'])}  ×{r.get('cycles', len(p) - 1)}")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="best")
    return _save(fig, path)


def plot_desired_residual(runs: dict[str, dict[str, Any]], path: Path) -> Path:
    """Top: cumulative motion per cycle, measured and predicted. Bottom: residual against
    desired motion on its own scale (the paper's Fig. TranslationPlot / RotationPlot)."""
    n = max(len(runs), 1)
    fig, axes = plt.subplots(2, n, figsize=(4.8 * n, 7.6), constrained_layout=True,
                             squeeze=False)
    names = {"x": "Δx (mm)", "y": "Δy (mm)", "theta": "Δθ (deg)"}
    for col, (label, r) in enumerate(runs.items()):
        ax, bx = axes[0][col], axes[1][col]
        pc = np.asarray(r.get("per_cycle") or [[0, 0, 0]], dtype=float)
        cum = np.vstack([[0, 0, 0], np.cumsum(pc, axis=0)])
        cyc = np.arange(len(cum))
        want, _sign = DESIRED.get(r.get("task", label), ("x", 1))
        w = ("x", "y", "theta").index(want)
        pred = r.get("predicted") or {}
        for k, a in enumerate(("x", "y", "theta")):
            desired = a == want
            ax.plot(cyc, cum[:, k], "-" if desired else "--", lw=2.5 if desired else 1.5,
                    color=_COLORS[k], label=f"{names[a]} {'desired' if desired else 'residual'}")
            if pred.get(a) is not None:
                ax.plot(cyc, cyc * pred[a], ":", color=_COLORS[k], lw=1.2,
                        label=f"{names[a]} predicted")
            if not desired:
                bx.plot(cum[:, w], cum[:, k], "-o", ms=3, color=_COLORS[k],
                        label=f"{names[a]} measured")
                if pred.get(a) is not None and pred.get(want) is not None:
                    bx.plot(cyc * pred[want], cyc * pred[a], ":", color=_COLORS[k],
                            label=f"{names[a]} predicted")
        ax.axhline(0, color="black", lw=0.5)
        ax.set_xlabel("cycle")
        ax.set_ylabel("cumulative motion, robot frame (mm / deg)")
        ax.set_title(f"{label}: {_cycle(r['states'])}")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
        bx.axhline(0, color="black", lw=0.5)
        bx.set_xlabel(f"desired: cumulative {names[want]}")
        bx.set_ylabel("residual: cumulative motion (mm / deg)")
        bx.set_title("residual against desired motion")
        bx.grid(alpha=0.3)
        bx.legend(fontsize=7)
    return _save(fig, path)


def convergence(trials: list[dict[str, Any]], states: list[str], weights: dict[str, float],
                every: int) -> tuple[list[int], dict[str, list[float]]]:
    """Mean 95% half-width per axis after every ``every`` learning samples."""
    est = Estimates(states, weights)
    xs: list[int] = []
    ys: dict[str, list[float]] = {"x": [], "y": [], "theta": []}
    n = 0
    for t in trials:
        if est.add_trial(t):
            n += 1
            if n % every == 0:
                ci = est.mean_ci()
                if all(v is not None for v in ci.values()):
                    xs.append(n)
                    for a in ys:
                        ys[a].append(float(ci[a]))  # type: ignore[arg-type]
    return xs, ys


def plot_convergence(trials: list[dict[str, Any]], states: list[str],
                     weights: dict[str, float], path: Path) -> Path:
    per_round = len(states) * (len(states) - 1)
    xs, ys = convergence(trials, states, weights, per_round)
    fig, ax = plt.subplots(figsize=(6.4, 4.2), constrained_layout=True)
    labels = {"x": "T$_x$ (mm)", "y": "T$_y$ (mm)", "theta": r"T$_\theta$ (deg)"}
    rounds = [x / per_round for x in xs]
    for k, a in enumerate(("x", "y", "theta")):
        ax.plot(rounds, ys[a], "-o", ms=3, color=_COLORS[k], label=labels[a])
    ax.set_xlabel(f"rounds ({per_round} learning transitions each)")
    ax.set_ylabel("mean 95% interval half-width")
    ax.set_yscale("log")
    from matplotlib.ticker import FormatStrFormatter, MaxNLocator

    ax.yaxis.set_major_formatter(FormatStrFormatter("%g"))
    vals = [v for a in ys for v in ys[a] if v > 0]
    if vals and max(vals) / min(vals) < 10:  # less than a decade: label the minor ticks too
        ax.yaxis.set_minor_formatter(FormatStrFormatter("%g"))
    else:
        from matplotlib.ticker import NullFormatter

        ax.yaxis.set_minor_formatter(NullFormatter())
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.grid(alpha=0.3, which="both")
    ax.legend()
    ax.set_title("learning convergence")
    return _save(fig, path)


def plot_navigation(arena: Any, plans: list[dict[str, Any]], poses: list[list[float]],
                    path: str | Path, goal: Any, tolerance: tuple[float, float]) -> Path:
    """The arena, the planned path (first plan bold, replans thin, each from its start),
    the executed track, and the footprint at the start, the goal and the end."""
    from matplotlib.patches import Circle, Polygon, Rectangle

    fig, ax = plt.subplots(figsize=(7.0, 6.0), constrained_layout=True)
    for x, y, r in np.asarray(arena.circles, dtype=float).reshape(-1, 3):
        ax.add_patch(Circle((x, y), r, color="0.55"))
    for poly in arena.polygons:
        ax.add_patch(Polygon(np.asarray(poly), color="0.55"))
    if arena.bounds is not None:
        x0, y0, x1, y1 = arena.bounds
        ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, fill=False, lw=1.5, color="k"))
    for n, pl in enumerate(plans):
        pts = np.array([pl["start"]] + [s["predicted"] for s in pl["segments"]])
        style = dict(color="#1f77b4", lw=2.0, ls="--", label="plan") if n == 0 else \
            dict(color="#ff7f0e", lw=0.8, ls=":", label="replans" if n == 1 else None)
        ax.plot(pts[:, 0], pts[:, 1], marker="." if n == 0 else None, **style)
        if n:
            ax.plot(pts[0, 0], pts[0, 1], "x", color="#ff7f0e", ms=6)
    g = np.asarray(goal, dtype=float)
    ax.add_patch(Circle((g[0], g[1]), tolerance[0], fill=False, color="#2ca02c", lw=1))
    _footprint(ax, g, "#2ca02c", "goal")
    if poses:
        p = np.asarray(poses, dtype=float)
        ax.plot(p[:, 0], p[:, 1], "-o", ms=2.5, color="#d62728", lw=1.2, label="executed")
        _footprint(ax, p[-1], "#d62728", "end")
    start = np.asarray(plans[0]["start"] if plans else (poses[0] if poses else g), dtype=float)
    _footprint(ax, start, "k", "start")
    ax.set_aspect("equal", adjustable="datalim")
    ax.autoscale_view()
    ax.margins(0.08)
    ax.set_xlabel("x (mm, world)")
    ax.set_ylabel("y (mm, world)")
    ax.set_title(f"navigate to ({g[0]:g}, {g[1]:g}, {g[2]:g}°): {len(plans)} plan(s)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    return _save(fig, Path(path))


def _footprint(ax: Any, pose: np.ndarray, color: str, label: str) -> None:
    from matplotlib.patches import Polygon

    from host.navigate.arena import HALF

    c, s = math.cos(math.radians(pose[2])), math.sin(math.radians(pose[2]))
    corners = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]]) * HALF
    pts = pose[:2] + corners @ np.array([[c, s], [-s, c]])
    ax.add_patch(Polygon(pts, fill=False, ec=color, lw=1.2, label=label))
    ax.plot([pose[0], pose[0] + 0.5 * HALF[0] * 2 * c * 0.5],
            [pose[1], pose[1] + 0.5 * HALF[0] * 2 * s * 0.5], color=color, lw=1.2)


def _cycle(states: list[str]) -> str:
    return " → ".join([*states, states[0]]) if states else "standing still"


def _save(fig: Any, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
