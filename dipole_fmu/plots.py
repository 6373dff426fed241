"""Figures of a run (matplotlib, PNG): flow lines and path (Fig. 1/3), states (Fig. 4/7), u2 and branch (Fig. 5)."""
from __future__ import annotations

from pathlib import Path

import numpy as np


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def plot_run(out_dir, t, data, states, reference=None, goal=(0.0, 0.0, 0.0), title=""):
    """Write the figures of one run; returns the list of PNG paths.

    Parameters
    ----------
    out_dir : path-like
    t : ndarray
    data : dict
        Recorded columns by ``component.variable``.
    states : list of str
        Columns of the plant state (x, y, theta or x1, x2, x3).
    reference : ndarray or None
        Monolithic reference at ``t``, shape (len(t), 3), drawn dashed.
    goal : tuple
        Goal pose, for the flow lines of a unicycle run.
    """
    plt = _plt()
    out_dir = Path(out_dir)
    paths = []
    unicycle = states[0].endswith(".x")
    if unicycle:
        from .fields import point_dipole_field
        from .laws.unicycle import to_goal_frame
        fig, ax = plt.subplots(figsize=(6, 5))
        x, y = data[states[0]], data[states[1]]
        span = max(np.max(np.abs(x - goal[0])), np.max(np.abs(y - goal[1])), 0.5) * 1.2
        gx, gy = np.meshgrid(np.linspace(goal[0] - span, goal[0] + span, 60), np.linspace(goal[1] - span, goal[1] + span, 60))
        c, s = np.cos(goal[2]), np.sin(goal[2])
        u = np.empty_like(gx)
        v = np.empty_like(gy)
        for idx in np.ndindex(gx.shape):
            xr, yr, _ = to_goal_frame(gx[idx], gy[idx], 0.0, *goal)
            fx, fy = point_dipole_field(xr, yr)
            u[idx], v[idx] = c * fx - s * fy, s * fx + c * fy
        ax.streamplot(gx, gy, u, v, color="0.75", density=1.2, linewidth=0.7)
        ax.plot(x, y, "C0", lw=2, label="co-simulation")
        if reference is not None:
            ax.plot(reference[:, 0], reference[:, 1], "C3--", lw=1, label="solve_ivp reference")
        ax.plot([x[0]], [y[0]], "ko")
        ax.plot([goal[0]], [goal[1]], "r*", ms=12)
        ax.set(xlabel="x (m)", ylabel="y (m)", title=title or "dipole flow lines and path", aspect="equal")
        ax.legend(loc="best")
        paths.append(out_dir / "path.png")
        fig.savefig(paths[-1], dpi=110, bbox_inches="tight")
        plt.close(fig)
    fig, axes = plt.subplots(3, 1, figsize=(7, 7), sharex=True)
    for i, (ax, col) in enumerate(zip(axes, states)):
        ax.plot(t, data[col], "C0", label="co-simulation")
        if reference is not None:
            ax.plot(t, reference[:, i], "C3--", lw=1, label="reference")
        ax.set_ylabel(col)
        ax.grid(alpha=0.3)
    axes[0].legend(loc="best")
    axes[-1].set_xlabel("t (s)")
    paths.append(out_dir / "states.png")
    fig.savefig(paths[-1], dpi=110, bbox_inches="tight")
    plt.close(fig)
    u2 = next((c for c in data if c.endswith(".u2")), None)
    branch = next((c for c in data if c.endswith(".branch")), None)
    if u2 is not None:
        fig, ax = plt.subplots(figsize=(7, 3.5))
        ax.plot(t, data[u2], "C0", label=u2)
        if branch is not None:
            b = data[branch]
            changed = np.flatnonzero(np.diff(b)) + 1
            for i in changed:
                ax.axvline(t[i], color="C1", lw=0.8, alpha=0.7)
            ax2 = ax.twinx()
            ax2.step(t, b, "C1", where="post", lw=1, label="branch")
            ax2.set_ylabel("branch")
        ax.set(xlabel="t (s)", ylabel=u2)
        ax.grid(alpha=0.3)
        paths.append(out_dir / "u2_branch.png")
        fig.savefig(paths[-1], dpi=110, bbox_inches="tight")
        plt.close(fig)
    return paths
