"""
A convergence map, and the dipole law against the polar baseline
================================================================

A small sweep over the Fig. 3 run's initial pose (5 x 5 positions x 4 headings; the docs' build
keeps it small, ``dipole-fmu sweep`` runs grids of any size), for the dipole law with its exact
heading, the polar-coordinates law of Aicardi et al., and the paper's heading rule, on the same
points: the map of the paper's rule, the comparison figure and its table.
"""
import matplotlib.image
import matplotlib.pyplot as plt

from _common import OUT_DIR, command

command("sweep", "fig3_unicycle", "--grid", "plant.x0=-1:1:5", "--grid", "plant.y0=-1:1:5", "--grid",
        "plant.theta0=0:6.283185307179586:4", "--stop-time", "20", "--versus", "polar", "--workers", "2",
        "--out", "sweep")

for name in ("dipole_paper/convergence_map.png", "versus.png"):  # the figures the sweep wrote, as written
    image = matplotlib.image.imread(OUT_DIR / "sweep" / name)
    fig = plt.figure(figsize=(image.shape[1] / 100, image.shape[0] / 100))
    fig.add_axes((0, 0, 1, 1)).imshow(image)
    fig.axes[0].set_axis_off()
