"""
The printed law (12) against the corrected one
==============================================

The law is designed so that the output h decays as ``dh/dt = -k h``. Along the unicycle (9) with
u1 = tanh r, ``dh/dt = 3 cos(2 phi - theta) dphi/dt - (D/2) u2``, and solving for u2 gives the
corrected (12), ``u2 = [2 k h + 6 u1 (x sin theta - y cos theta) cos(2 phi - theta) / r^2] / D``;
the paper prints a minus sign on the second term. Integrated from the Fig. 3 start (k = 1) over
the first second, before either reaches the band around D = 0: the corrected law's h follows
``h(0) exp(-k t)`` to the integrator's tolerance, the printed one's does not.
"""
import math

import matplotlib.pyplot as plt
import numpy as np
from scipy.integrate import solve_ivp

from dipole_fmu.core.plants import unicycle_rhs
from dipole_fmu.core.unicycle import dipole_output, regular_u2

K = 1.0


def printed_u2(x, y, theta):
    """(12) as printed: the second term's sign reversed."""
    phi, r2 = math.atan2(y, x), x * x + y * y
    d = 3.0 * math.cos(2.0 * phi - theta) + math.cos(theta)
    u1 = math.tanh(math.sqrt(r2))
    return (2.0 * K * dipole_output(x, y, theta)
            - 6.0 * u1 * (x * math.sin(theta) - y * math.cos(theta)) * math.cos(2.0 * phi - theta) / r2) / d


def closed_loop(u2_law):
    def rhs(t, q):
        u1 = math.tanh(math.hypot(q[0], q[1]))
        return unicycle_rhs(t, q, (u1, u2_law(*q)), None)
    return rhs


t = np.linspace(0.0, 1.0, 201)
start = (0.1, 0.5, -math.pi / 2)
fig, ax = plt.subplots(figsize=(7, 4), layout="constrained")
for label, law in (("corrected (12)", lambda x, y, th: regular_u2(x, y, th, K)), ("printed (12)", printed_u2)):
    q = solve_ivp(closed_loop(law), (0.0, 1.0), start, t_eval=t, rtol=1e-10, atol=1e-12).y
    h = np.array([dipole_output(*state) for state in q.T])
    ax.plot(t, h, label=label)
ax.plot(t, dipole_output(*start) * np.exp(-K * t), "k:", label="h(0) exp(-k t), what the law must give")
ax.set(xlabel="t (s)", ylabel="h (-)", title="The output h from the Fig. 3 start, k = 1")
ax.grid(alpha=0.3)
fig.legend(loc="outside lower center", ncols=3, fontsize="small", frameon=False)
