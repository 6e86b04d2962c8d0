"""Copy a (possibly unfinished) ``deconav reproduce`` directory into the repository, small files
only, so a later session on a fresh machine can continue it or rebuild its report.

    python scripts/save_reproduce_state.py out/reproduce-full benchmarks/results/reproduce-full
    PYTHONPATH=<worktree at the commit it ran>/src deconav reproduce --profile full \\
        --out benchmarks/results/reproduce-full

Kept: every run's config, metrics, job marker and final models; the checkpoint of a training run
that has not finished (a few hundred kB for PPO); every evaluation, figure, picture, the job list
and the report. Dropped: logs, TensorBoard events and the checkpoints of finished runs (DDPG's
holds its replay buffer, 80 MB).
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

KEEP = {"config.yaml", "metrics.csv", "job.json", "model.pt", "best.pt", "checkpoint.pt",
        "report.md", "jobs.sh"}  # fmt: skip
KEEP_SUFFIX = {".json", ".png", ".gif"}


def main(src: str, dst: str) -> None:
    src_root, dst_root = Path(src), Path(dst)
    total = 0
    for path in sorted(src_root.rglob("*")):
        if not path.is_file() or "tb" in path.relative_to(src_root).parts:
            continue
        if path.name not in KEEP and path.suffix not in KEEP_SUFFIX:
            continue
        if path.name == "checkpoint.pt" and (path.parent / "job.json").is_file():
            continue  # finished: the checkpoint is not needed any more
        target = dst_root / path.relative_to(src_root)
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(path, target)
        total += path.stat().st_size
    print(f"{dst_root}: {total / 1e6:.1f} MB copied")


if __name__ == "__main__":
    main(*sys.argv[1:3])
