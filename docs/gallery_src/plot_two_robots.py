"""
Two robots, two goals, one system
=================================

Two unicycles with their own dipole controllers and goals in one co-simulation (no cross-talk):
one panel per robot in every figure.
"""
from _common import run_with_figures

result, figures = run_with_figures("two_robots")
print(result.summary["status"], "at t =", result.summary["end_time"])
