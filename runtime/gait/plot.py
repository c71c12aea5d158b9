"""Plots like the thesis' Fig. 5.4 / 5.6: CoM and ZMP against the footsteps in x, y, z over time."""

from __future__ import annotations

import os

import numpy as np

SOLE_LENGTH = 0.15  # [m] NAO sole box (x)
SOLE_WIDTH = 0.075  # [m] (y)


def _contacts(t: np.ndarray, foot: np.ndarray, support: np.ndarray,
              swing_code: int) -> list[tuple[float, float, np.ndarray]]:
    """Intervals (t0, t1, pose) during which a foot is on the ground."""
    on_ground = support != swing_code
    intervals = []
    start = None
    for k in range(len(t)):
        if on_ground[k] and start is None:
            start = k
        if (not on_ground[k] or k == len(t) - 1) and start is not None:
            end = k
            intervals.append((float(t[start]), float(t[end]), foot[start]))
            start = None
    return intervals


def plot_gait(path: str | os.PathLike[str], t: np.ndarray, com: np.ndarray, zmp: np.ndarray,
              left_foot: np.ndarray, right_foot: np.ndarray, support: np.ndarray, *,
              title: str = "", measured_com: np.ndarray | None = None,
              zmp_box_z: float = 0.05) -> None:
    """Write a PNG with three panels (x, y, z against time).

    Footsteps are drawn as green boxes (the sole's extent along the axis, for
    the time the foot is on the ground), the CoM and ZMP as lines.
    ``support`` codes: 0 double, 1 left, 2 right (the left foot swings when
    the right supports, code 2).
    """
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt
    from matplotlib.patches import Rectangle

    fig, axes = plt.subplots(3, 1, figsize=(10, 8), sharex=True)
    contacts = {"left": _contacts(t, left_foot, support, 2),
                "right": _contacts(t, right_foot, support, 1)}
    colours = {"left": "#2ca02c", "right": "#98df8a"}
    for axis, ax in enumerate(axes):
        for side, intervals in contacts.items():
            for t0, t1, pose in intervals:
                c, s = abs(np.cos(pose[3])), abs(np.sin(pose[3]))
                if axis == 0:
                    half = 0.5 * (SOLE_LENGTH * c + SOLE_WIDTH * s)
                elif axis == 1:
                    half = 0.5 * (SOLE_LENGTH * s + SOLE_WIDTH * c)
                else:
                    half = 0.5 * zmp_box_z
                lo = pose[axis] - half if axis < 2 else pose[2]
                height = 2 * half if axis < 2 else half
                ax.add_patch(Rectangle((t0, lo), t1 - t0, height, facecolor=colours[side],
                                       edgecolor="#1b5e20", alpha=0.5, lw=0.8))
        ax.plot(t, zmp[:, axis], color="#d62728", lw=1.2, label="ZMP")
        ax.plot(t, com[:, axis], color="#1f77b4", lw=1.6, label="CoM")
        if measured_com is not None:
            ax.plot(t, measured_com[:, axis], color="#1f77b4", lw=1.0, ls="--",
                    label="CoM (measured)")
        ax.set_ylabel(f"{'xyz'[axis]} [m]")
        ax.grid(True, alpha=0.3)
        ax.autoscale_view()
    handles, _ = axes[0].get_legend_handles_labels()
    handles += [Rectangle((0, 0), 1, 1, facecolor=colours[side], edgecolor="#1b5e20",
                          alpha=0.5, label=f"{side} sole") for side in ("left", "right")]
    axes[0].legend(handles=handles, loc="upper left", fontsize=8)
    axes[-1].set_xlabel("t [s]")
    axes[2].set_title("z (boxes: support sole height to + d_z/2)", fontsize=8)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(os.fspath(path), dpi=110)
    plt.close(fig)
