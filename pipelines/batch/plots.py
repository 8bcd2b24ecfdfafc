"""The batch's plot: grasp success per object shape and per attempt index."""

from __future__ import annotations


def plot_success(summary: dict, path: str) -> str:
    """Bar charts of the grasp success rate per object shape and per attempt index, counts annotated."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg  # no pyplot: no global backend state
    from matplotlib.figure import Figure

    fig = Figure(figsize=(11, 4.2), dpi=100)
    FigureCanvasAgg(fig)
    panels = (("success_per_shape", "object shape"), ("success_per_attempt_index", "attempt index (0 = first)"))
    for i, (key, xlabel) in enumerate(panels):
        ax = fig.add_subplot(1, 2, i + 1)
        table = summary[key]
        names = list(table)
        rates = [table[n]["rate"] for n in names]
        bars = ax.bar(range(len(names)), rates, color="tab:blue")
        for bar, n in zip(bars, names, strict=True):
            ax.annotate(f"{table[n]['successes']}/{table[n]['attempts']}", (bar.get_x() + bar.get_width() / 2,
                        bar.get_height()), ha="center", va="bottom", fontsize=8, xytext=(0, 2),
                        textcoords="offset points")
        ax.set_xticks(range(len(names)), names, rotation=30 if i == 0 else 0, ha="right" if i == 0 else "center")
        ax.set_ylim(0, 1.12)
        ax.set_xlabel(xlabel)
        ax.set_ylabel("grasp success rate")
        if not names:
            ax.text(0.5, 0.5, "no attempts", ha="center", va="center", transform=ax.transAxes)
    fig.suptitle(f"{summary['scene']} / {summary['planner']}: {summary['successes']}/{summary['attempts']} grasps, "
                 f"{summary['rounds']} rounds" + (f", {summary['errors']} errors" if summary["errors"] else ""))
    fig.tight_layout()
    fig.savefig(path, format="png")
    return path
