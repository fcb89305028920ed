"""The demo report: ``report.json`` (the exact shape of issue #6) and ``report.md``.

report.json is
``{"preset", "surface", "seed", "rewards": <manduca.rewards/1>, "gaits": {TASK: <optimize
--json>}, "executed": {TASK: {"cycles", "dx_per_cycle", "dy_per_cycle",
"dtheta_per_cycle", "predicted": {"x", "y", "theta"}}}, "trials", "wall_s", "device_s",
"link": {counters}}`` in mm and degrees. ``trials`` counts the transitions run while
learning (learning trials, repositioning moves and failures; not the calibration).
A task whose best answer is standing still has no ``executed`` entry.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from host.rewards import Rewards

KEYS = ("preset", "surface", "seed", "rewards", "gaits", "executed", "trials", "wall_s",
        "device_s", "link")
EXECUTED_KEYS = ("cycles", "dx_per_cycle", "dy_per_cycle", "dtheta_per_cycle", "predicted")


def build_report(*, preset: str, surface: str, seed: int, rewards: Rewards,
                 gaits: dict[str, dict[str, Any]], executed: dict[str, dict[str, Any]],
                 trials: int, wall_s: float, device_s: float, link: dict[str, Any]
                 ) -> dict[str, Any]:
    return {"preset": preset, "surface": surface, "seed": seed, "rewards": rewards.to_dict(),
            "gaits": gaits, "executed": executed, "trials": trials, "wall_s": wall_s,
            "device_s": device_s, "link": link}


def _matrix_md(rewards: Rewards, key: str) -> list[str]:
    ci = (rewards.meta or {}).get("ci95", {}).get(key)
    head = "| from \\ to | " + " | ".join(rewards.states) + " |"
    lines = [head, "|" + "---|" * (rewards.K + 1)]
    for i, s in enumerate(rewards.states):
        cells = []
        for j in range(rewards.K):
            if i == j:
                cells.append("·")
                continue
            h = ci[i][j] if ci else None
            cells.append(f"{rewards.T[key][i, j]:+.2f}" + (f" ± {h:.2f}" if h is not None else ""))
        lines.append(f"| **{s}** | " + " | ".join(cells) + " |")
    return lines


def _ratio(m: float, p: float | None) -> str:
    if p is None or abs(p) < 0.5:  # a ratio of two near-zero residuals means nothing
        return "-"
    return f"{m / p:.2f}"


def report_markdown(rep: dict[str, Any], meta: dict[str, Any], plots: list[Path],
                    run_dir: Path, motion_s: float | None = None) -> str:
    from host.rewards import from_dict

    rw = from_dict(rep["rewards"])
    fw = meta.get("firmware", {})
    out = [f"# manduca demo: {rep['preset']} on {rep['surface']} (seed {rep['seed']})", "",
           f"- firmware {fw.get('fw_version', '?')} ({fw.get('git_sha', '?')}) on "
           f"{fw.get('board', '?')}, {fw.get('mechanisms', '?')} mechanisms "
           f"({', '.join(fw.get('mech_types') or [])})",
           f"- learning: {meta.get('rounds')} Euler rounds of "
           f"{meta.get('transitions_per_round')} transitions, settle {meta.get('settle_s')} s, "
           f"pose source `{meta.get('pose', {}).get('spec')}`",
           f"- {rep['trials']} learning transitions; wall {rep['wall_s']:.1f} s (up to this "
           f"report), device clock "
           f"{rep['device_s']:.1f} s"
           + (f"; the robot's own motion and settle time while learning: {motion_s:.0f} s "
              "(what the real robot would take at least; the device clock also counts "
              "host round trips at the emulator's speed factor)" if motion_s else ""), "",
           "## Learned reward matrices (mean ± 95% interval, mm and degrees)", ""]
    for key, name in (("Tx", "T_x (mm)"), ("Ty", "T_y (mm)"), ("Ttheta", "T_θ (deg)")):
        out += [f"**{name}**", "", *_matrix_md(rw, key), ""]
    out += ["## Chosen gaits", "",
            "P(beats still), P(beats runner-up): how sure the learned std and trial counts "
            "make it that the gait beats standing still, and the next best gait "
            "(host.gaits.confidence).", "",
            "| task | gait | cost | J_x | J_y | J_θ | P(beats still) | P(beats runner-up) "
            "| method |",
            "|---|---|---|---|---|---|---|---|---|"]
    for task, g in rep["gaits"].items():
        b = g["best"]
        gait = " → ".join([*b["states"], b["states"][0]]) if b["states"] else \
            "standing still (no gait beats it)"
        how = str(g.get("method"))
        if not g.get("optimal", True):
            how += f" (gap {g.get('gap')})"
        conf = g.get("confidence")
        p = "-" if not conf else f"{conf['p_beats_still']:.3f}" + \
            ("" if conf["clear"] else " (not clear)")
        ru = conf.get("p_beats_runner_up") if conf else None
        pr = "-" if ru is None else f"{ru:.3f}"
        out.append(f"| {task} | {gait} | {b['cost']:+.2f} | {b['J']['x']:+.2f} | "
                   f"{b['J']['y']:+.2f} | {b['J']['theta']:+.2f} | {p} | {pr} | {how} |")
    out += ["", "## Predicted against measured, per cycle", "",
            "| task | cycles | Δx mm (pred) | Δy mm (pred) | Δθ deg (pred) | x ratio | θ ratio |",
            "|---|---|---|---|---|---|---|"]
    for task, e in rep["executed"].items():
        p = e["predicted"] or {}
        out.append(f"| {task} | {e['cycles']} | {e['dx_per_cycle']:+.2f} ({p.get('x', 0):+.2f}) "
                   f"| {e['dy_per_cycle']:+.2f} ({p.get('y', 0):+.2f}) | "
                   f"{e['dtheta_per_cycle']:+.2f} ({p.get('theta', 0):+.2f}) | "
                   f"{_ratio(e['dx_per_cycle'], p.get('x'))} | "
                   f"{_ratio(e['dtheta_per_cycle'], p.get('theta'))} |")
    out += ["", "## Link counters", "", "| counter | value |", "|---|---|"]
    out += [f"| {k} | {v} |" for k, v in sorted(rep["link"].items())]
    out += ["", "## Plots", ""]
    for p in plots:
        rel = p.relative_to(run_dir) if p.is_relative_to(run_dir) else p
        out += [f"![{p.stem}]({rel})", ""]
    return "\n".join(out) + "\n"
