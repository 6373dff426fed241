"""
On wheels limited to 5 rad/s
============================

The dipole law against the polar baseline on a differential-drive robot whose wheels are limited
to 5 rad/s (``scale``: the commanded wheel speeds scaled down together, the same path, slower), on
a small grid of initial poses (4 x 4 positions x 4 headings; the text of "The control laws" reports
the 1,568-point sweep).
"""
import matplotlib.image
import matplotlib.pyplot as plt

from _common import OUT_DIR, command

command("sweep", "unicycle_wheel_limits", "--grid", "plant.x0=-1.5:1.5:4", "--grid", "plant.y0=-1.5:1.5:4", "--grid",
        "plant.theta0=0:6.283185307179586:4", "--set", "plant.w_max=5", "--stop-time", "30", "--versus", "polar",
        "--workers", "2", "--out", "wheel_limits")

image = matplotlib.image.imread(OUT_DIR / "wheel_limits" / "versus.png")  # the figure the sweep wrote, as written
fig = plt.figure(figsize=(image.shape[1] / 100, image.shape[0] / 100))
fig.add_axes((0, 0, 1, 1)).imshow(image)
fig.axes[0].set_axis_off()
