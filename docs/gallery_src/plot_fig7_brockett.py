"""
Brockett's integrator against its continuous reference
=======================================================

The Brockett-integrator law (17) from the paper's Fig. 6/7 start, co-simulated at h = 1 ms and
integrated in continuous time (``--reference``: ``solve_ivp``, the branch switches located by
events): the path in the 3-D state space, and beside every state its deviation from the reference.
"""
from _common import run_with_figures

result, figures = run_with_figures("fig7_brockett", reference=True)
deviation = result.summary["reference"]["controller"]["max_deviation"]
print("largest deviation from the reference:", ", ".join(f"{k} {v:.2e}" for k, v in deviation.items()))
