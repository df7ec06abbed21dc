"""`ancf-petsc plot`: history.csv columns of result folders as one PNG (matplotlib, Agg)."""
import csv
from pathlib import Path
from typing import Any, Union

import numpy as np

__all__ = ["plot_histories", "read_history"]


def read_history(path: Union[str, Path]) -> dict[str, np.ndarray]:
    path = Path(path)
    if path.is_dir():
        path = path / "history.csv"
    with open(path) as f:
        rows = list(csv.reader(f))
    header, data = rows[0], np.array(rows[1:], float) if len(rows) > 1 else np.zeros((0, len(rows[0])))
    return {name: data[:, k] for k, name in enumerate(header)}


def plot_histories(args: Any) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    labels = args.labels.split(",") if args.labels else [str(r) for r in args.results]
    fig, ax = plt.subplots(figsize=(6, 4.5))
    for res, label in zip(args.results, labels):
        h = read_history(res)
        for col in (args.x, args.y):
            if col not in h:
                raise SystemExit(f"ancf-petsc plot: {res}: no column {col!r} (columns: {', '.join(h)})")
        ax.plot(np.r_[0.0, h[args.x] * args.xscale], np.r_[0.0, h[args.y] * args.yscale], "o-", ms=3, label=label)
    if args.reference:
        cx, cy = (int(c) for c in args.ref_columns.split(","))
        ref = np.loadtxt(args.reference, delimiter=",", skiprows=2)
        ax.plot(ref[:, cx], ref[:, cy], "k+", label="reference")
    ax.set_xlabel(f"{args.x} x {args.xscale:g}" if args.xscale != 1 else args.x)
    ax.set_ylabel(f"{args.y} x {args.yscale:g}" if args.yscale != 1 else args.y)
    ax.set_title(args.title, fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(args.output, dpi=120)
    print(f"wrote {args.output}")
