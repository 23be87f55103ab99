"""Pictures of scenarios (matplotlib, Agg backend: no display needed)."""

from __future__ import annotations

import io
from pathlib import Path

from scenarios.model import Scenario
from swarm.infra.atomic_files import atomic_write_bytes


def plot_scenario(sc: Scenario, out: Path, *, agents: bool = True, dpi: int = 110) -> Path:
    """Draw the task points (coloured by weight), charge points and agents' start positions
    on the km grid; write a PNG atomically."""
    import matplotlib

    matplotlib.use("Agg")  # before pyplot: headless machines, no display
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    aspect = sc.height / sc.width
    fig, ax = plt.subplots(figsize=(7.0, max(3.5, min(7.0 * aspect + 0.8, 10.0))))
    try:
        if agents:
            for group, marker, label in ((sc.workers, ".", "workers"), (sc.uavs, "x", "UAVs"),
                                         (sc.vehicles, "s", "vehicles")):
                if group:
                    ax.scatter([a.x for a in group], [a.y for a in group], s=10, marker=marker,
                               c="0.6", alpha=0.6, linewidths=0.8, label=f"{label} ({len(group)})")
        if sc.tasks:
            weights = [t.weight for t in sc.tasks]
            varied = max(weights) > min(weights)
            # tasks drawn larger than charges: where both sit on one station, both show
            pts = ax.scatter([t.x for t in sc.tasks], [t.y for t in sc.tasks], s=80,
                             c=weights if varied else "tab:blue", cmap="viridis" if varied else None,
                             edgecolors="k", linewidths=0.4, label=f"task points ({len(sc.tasks)})",
                             zorder=3)
            if varied:
                fig.colorbar(pts, ax=ax, shrink=0.8, label="task weight")
        if sc.charges:
            ax.scatter([c.x for c in sc.charges], [c.y for c in sc.charges], s=35, marker="^",
                       c="tab:red", edgecolors="k", linewidths=0.5,
                       label=f"charge points ({len(sc.charges)})", zorder=4)
        # the area's border, with a margin so that markers on it are not cut in half
        ax.add_patch(Rectangle((0, 0), sc.width, sc.height, fill=False, linewidth=1.0))
        m = 0.02 * max(sc.width, sc.height)
        ax.set_xlim(-m, sc.width + m)
        ax.set_ylim(-m, sc.height + m)
        ax.set_aspect("equal")
        step = 1.0 if max(sc.width, sc.height) <= 40 else 5.0
        ax.set_xticks([i * step for i in range(int(sc.width / step) + 1)], minor=True)
        ax.set_yticks([i * step for i in range(int(sc.height / step) + 1)], minor=True)
        ax.grid(which="both", color="0.9", linewidth=0.5)
        ax.set_xlabel("x (km, east)")
        ax.set_ylabel("y (km, north)")
        ax.set_title(f"{sc.name}: {sc.width:g} x {sc.height:g} km, {len(sc.tasks)} tasks, "
                     f"{len(sc.charges)} charges", fontsize=10)
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.1), ncol=3, fontsize=8,
                  frameon=False)
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight")
    finally:
        plt.close(fig)
    return atomic_write_bytes(Path(out), buf.getvalue())
