"""A short Markdown report of one evaluation, with the run's learning curve when there is one."""

from __future__ import annotations

import csv
import json
from pathlib import Path

from deconav.evaluation.evaluate import Evaluation


def _pct(x: float) -> str:
    return f"{100 * x:.1f} %"


def learning_curve_png(run_dir: Path, out_png: Path) -> bool:
    """Plot episode return and greedy eval success over steps from ``metrics.csv``."""
    metrics = run_dir / "metrics.csv"
    if not metrics.is_file():
        return False
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with metrics.open(newline="") as f:
        rows = list(csv.DictReader(f))
    steps = [int(r["global_step"]) for r in rows if r["episode_return"]]
    ret = [float(r["episode_return"]) for r in rows if r["episode_return"]]
    ev = [
        (int(r["global_step"]), float(r["eval_success_rate"]))
        for r in rows
        if r["eval_success_rate"]
    ]
    fig, ax = plt.subplots(1, 2, figsize=(9, 3.2))
    ax[0].plot(steps, ret, lw=1)
    ax[0].set(xlabel="environment steps", ylabel="episode return (training)")
    if ev:
        ax[1].plot([s for s, _ in ev], [100 * p for _, p in ev], marker="o")
    ax[1].set(xlabel="environment steps", ylabel="greedy success (%)", ylim=(0, 102))
    from matplotlib.ticker import FuncFormatter

    for a in ax:
        a.grid(alpha=0.3)
        a.xaxis.set_major_formatter(FuncFormatter(lambda x, _: f"{x / 1000:.0f}k"))
    fig.tight_layout()
    out_png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out_png, dpi=110)
    plt.close(fig)
    return True


def write_report(ev: Evaluation, path: str | Path, command: str | None = None) -> Path:
    """Write ``path`` (Markdown) and, for a run directory, a learning-curve PNG beside it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    s = ev.summary()
    lo, hi = s["success_ci95"]
    lines = [
        f"# {s['controller']} on {s['scenario']}",
        "",
        f"{s['episodes']} seeded episodes (suite seed {s['seed']}), {s['wall_time_s']:.1f} s.",
        "",
        "| metric | value |",
        "|---|---|",
        f"| success | {_pct(s['success_rate'])} (95 % Wilson interval {_pct(lo)} - {_pct(hi)}) |",
        f"| collision | {_pct(s['collision_rate'])} |",
        f"| timeout | {_pct(s['timeout_rate'])} |",
    ]
    if s["path_length_mean"] is not None:
        a, b = s["path_length_ci95"]
        lines.append(
            f"| path length of successes | {s['path_length_mean']:.2f} m ({a:.2f} - {b:.2f}) |"
        )
    if s["path_ratio_mean"] is not None:
        a, b = s["path_ratio_ci95"]
        lines.append(
            f"| path-difference ratio (L - L*) / L* | {100 * s['path_ratio_mean']:.1f} % "
            f"({100 * a:.1f} - {100 * b:.1f}) |"
        )
    if s["steps_mean"] is not None:
        lines.append(f"| steps to goal | {s['steps_mean']:.0f} ({s['time_to_goal_mean']:.1f} s) |")
    if s.get("smoothness_mean") is not None:
        lines.append(
            f"| smoothness, mean \\|change of w\\| per step | {s['smoothness_mean']:.3f} rad/s |"
        )
    lines.append(f"| mean minimum clearance | {s['min_clearance_mean']:.3f} m |")
    run_dir = Path(s["controller"])
    if run_dir.is_dir():
        png = path.with_name(path.stem + "-curve.png")
        if learning_curve_png(run_dir, png):
            lines += ["", f"![learning curve]({png.name})"]
        cfg = run_dir / "config.yaml"
        if cfg.is_file():
            lines += ["", "Training configuration:", "", "```yaml", cfg.read_text().strip(), "```"]
    if command:
        lines += ["", "Regenerate with:", "", "```bash", command, "```"]
    lines += ["", "Summary as JSON:", "", "```json", json.dumps(s, indent=1), "```", ""]
    path.write_text("\n".join(lines))
    return path
