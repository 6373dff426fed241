"""
The paper's Fig. 3/4/5 run
==========================

The unicycle from (0.1, 0.5, -pi/2) to the origin under the dipole law (12)/(13) with
u1 = tanh r: its path over the dipole flow lines of the goal (Fig. 3), its states (Fig. 4) and its
inputs and active branch (Fig. 5), co-simulated with the Gauss-Seidel master at h = 1 ms. It ends
at the opposite heading, which the paper's law reaches and the goal test accepts. The path figure
is also the README's (``docs/path.png``; ``tests/test_docs.py`` fails when that copy differs from
what this script makes).
"""
from _common import README_FIGURE, run_with_figures

result, figures = run_with_figures("fig3_unicycle")
print(f"{result.summary['status']} at t = {result.summary['end_time']:.3f} s "
      f"after {result.summary['steps']} steps")

figures["path.png"].savefig(README_FIGURE, dpi=110, pil_kwargs={"compress_level": 1})  # (as dipole-fmu run writes it)
