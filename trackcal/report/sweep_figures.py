"""Figures of a sweep's results table: each metric against each swept variable (mean and spread over the seeds)."""

from __future__ import annotations

import contextlib
import json
import math
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from trackcal.report.figures import save_figure

__all__ = ["plot_metric", "write_summary_plots", "value_label"]


def value_label(value: Any) -> str:
    """A swept value as a short label: floats with ``%g``, lists and mappings as compact JSON."""
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, (list, dict)):
        return json.dumps(value, separators=(",", ":"))
    return str(value)


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def plot_metric(table: Any, x: str, y: str, *, ax: Any, group_by: Sequence[str] = ()) -> None:
    """Draw ``y`` against ``x`` on ``ax``: mean over the seeds with their standard deviation as error bars.

    Parameters
    ----------
    table
        The results table.
    x
        Column of the swept variable (numeric, on a log axis when it spans
        a factor of 10 or more, or categorical).
    y
        Column of the metric.
    ax
        Matplotlib axes.
    group_by
        Columns whose combinations are drawn as separate series.
    """
    data = table[[x, y, *group_by]].dropna(subset=[y])
    xs = list(dict.fromkeys(data[x].tolist()))
    numeric = bool(xs) and all(_is_number(v) for v in xs)
    if numeric:
        xs = sorted(xs)
        positions = {value: float(value) for value in xs}
    else:
        positions = {value: float(index) for index, value in enumerate(xs)}
    groups = list(data.groupby(list(group_by), sort=False, dropna=False)) if group_by else [((), data)]
    for number, (key, frame) in enumerate(groups):
        # categories: markers side by side (no lines: there is no order between them)
        dodge = 0.0 if numeric or len(groups) == 1 else 0.3 * (number / (len(groups) - 1) - 0.5)
        statistics = frame.groupby(x, sort=False)[y].agg(["mean", "std", "count"])
        statistics = statistics.loc[[v for v in xs if v in statistics.index]]
        spread = statistics["std"].fillna(0.0).to_numpy()
        label = None
        if group_by:
            parts = key if isinstance(key, tuple) else (key,)
            label = ", ".join(
                f"{name.removeprefix('sweep.')}={value_label(value)}" for name, value in zip(group_by, parts)
            )
        ax.errorbar(
            [positions[v] + dodge for v in statistics.index],
            statistics["mean"].to_numpy(),
            yerr=spread,
            marker="o",
            capsize=3,
            linestyle="-" if numeric else "none",
            label=label,
        )
    if numeric:
        if xs and min(xs) > 0 and max(xs) >= 10 * min(xs):
            ax.set_xscale("log")
            ax.minorticks_off()
        if len(xs) <= 12:  # ticks at the swept values
            ax.set_xticks([positions[v] for v in xs])
            ax.set_xticklabels([value_label(v) for v in xs])
    else:
        ax.set_xticks(list(positions.values()))
        ax.set_xticklabels([str(v).replace(", ", "\n") for v in xs], fontsize=8)
        ax.set_xlim(-0.5, len(xs) - 0.5)
    with contextlib.suppress(AttributeError):  # plain numbers on the metric axis, no offset
        ax.yaxis.get_major_formatter().set_useOffset(False)
    ax.set_xlabel(x.removeprefix("sweep."))
    ax.set_ylabel(y)
    ax.grid(True, alpha=0.3)
    per_point = int(data.groupby([x, *group_by], dropna=False).size().max()) if len(data) else 0
    suffix = f"\nmean and SD of {per_point} cases per point" if per_point > 1 else ""
    ax.set_title(f"{y} vs {x.removeprefix('sweep.')}{suffix}", fontsize=9)
    if group_by:
        ax.legend(fontsize=7)


def write_summary_plots(
    table: Any, axes: Sequence[str], metrics: Sequence[str], out_dir: str | Path, *, max_series: int = 8
) -> list[Path]:
    """One PNG per metric and swept variable: ``plots/<metric>__vs__<variable>.png``.

    The other swept variables become separate series when they have at most
    ``max_series`` combinations (else they are pooled with the seeds).
    Matplotlib is imported here (Agg backend).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    axis_columns = [f"sweep.{axis}" for axis in axes if f"sweep.{axis}" in table]
    if not axis_columns and "seed" in table and table["seed"].nunique() > 1:
        axis_columns = ["seed"]
    for x in axis_columns:
        others = [c for c in axis_columns if c != x]
        group_by = others if others and len(table[others].drop_duplicates()) <= max_series else []
        for y in metrics:
            figure, ax = plt.subplots(figsize=(6.4, 4.2))
            try:
                plot_metric(table, x, y, ax=ax, group_by=group_by)
                figure.tight_layout()
                name = f"{_file_stem(y)}__vs__{_file_stem(x.removeprefix('sweep.'))}.png"
                written.append(save_figure(figure, out_dir / name, dpi=100))
            finally:
                plt.close(figure)
    return written


def _file_stem(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "_", text).strip("_") or "x"
