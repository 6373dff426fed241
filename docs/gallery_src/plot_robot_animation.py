"""
The robot following the dipole field
====================================

The Fig. 3 run as an animation: the unicycle (an arrow at its pose) along its path over the flow
lines of its goal, every 0.1 s of the co-simulation.
"""
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.animation import FuncAnimation

from _common import run_with_figures
from dipole_fmu.analysis.plots import flow_lines

result, figures = run_with_figures("fig3_unicycle")
for fig in figures.values():  # (this page shows the animation only)
    plt.close(fig)
t, x, y, theta = result.t, result.data["plant.x"], result.data["plant.y"], result.data["plant.theta"]
frames = np.searchsorted(t, np.arange(0.0, t[-1], 0.1))

fig, ax = plt.subplots(figsize=(5, 5))
span = 0.65
flow_lines(ax, (0.0, 0.0, 0.0), span)
ax.set(aspect="equal", xlabel="x (m)", ylabel="y (m)", title="fig3_unicycle: the dipole law at work")
ax.plot([0.0], [0.0], "C3*", ms=12)
trail, = ax.plot([], [], "C0", lw=2)
robot = ax.quiver([x[0]], [y[0]], [np.cos(theta[0])], [np.sin(theta[0])], color="k", angles="xy",
                  scale_units="xy", scale=1 / 0.08, width=0.012)


def draw(k):
    trail.set_data(x[:k + 1], y[:k + 1])
    robot.set_offsets([[x[k], y[k]]])
    robot.set_UVC([np.cos(theta[k])], [np.sin(theta[k])])
    return trail, robot


animation = FuncAnimation(fig, draw, frames=frames, interval=50, blit=True)
