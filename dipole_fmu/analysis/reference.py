"""Independent monolithic reference: the closed loop in continuous time, by scipy's solve_ivp.

No FMU and no sampling: the control law is evaluated at every right-hand-side call.  The
switching laws' branch is held between events (solve_ivp event functions on the switching
conditions), so the reference switches exactly where the continuous-time law would.
"""
from __future__ import annotations


import numpy as np
from scipy.integrate import solve_ivp



def model(model):
    """The declaration of a model given by name (a key of :data:`dipole_fmu.fmu.models.MODELS`) or class."""
    from ..fmu.models import MODELS
    return MODELS[model] if isinstance(model, str) else model


def closed_loop_reference(controller, plant, x0, gains, t_eval, plant_parameters=None, rtol=1e-10, atol=1e-12):
    """The states of :func:`closed_loop_solution` (the continuous-time closed loop).

    Returns
    -------
    numpy.ndarray, shape (len(t_eval), number of states)
    """
    return closed_loop_solution(controller, plant, x0, gains, t_eval, plant_parameters, rtol, atol)[0]


def reference_inputs(controller, states, branches, gains):
    """The inputs (u1, u2) along a reference: the law at each state with its branch held.

    Returns
    -------
    numpy.ndarray, shape (len(states), 2)
    """
    law = model(controller).law
    return np.array([law(*q, gains, int(b), hold=True)[:2] for q, b in zip(states, branches)], dtype=float)


def closed_loop_solution(controller, plant, x0, gains, t_eval, plant_parameters=None, rtol=1e-10, atol=1e-12,
                         switches=None):
    """Integrate the continuous-time closed loop of a controller and a plant (their declarations).

    The law is the controller's :attr:`~dipole_fmu.fmu.controllers.ControllerModel.law`, the plant's
    kinematics its :attr:`~dipole_fmu.fmu.plants.PlantModel.rhs`. The branch is held between the
    controller's switching events (the law is evaluated with ``hold=True``); at an event the next
    branch follows from which switching condition was met.

    Parameters
    ----------
    controller, plant : str or type
        Model names (``"DipoleUnicycleController"``, ``"UnicyclePlant"``) or declarations.
    x0 : sequence of float
        Initial plant state.
    gains : UnicycleGains or BrockettGains
    t_eval : array_like
        Increasing times at which to return the state (the first is the start time).
    plant_parameters : dict or None
        The plant's step parameters (its declaration's defaults where not given).
    switches : list or None
        If given, ``(time, branch before, branch after)`` of every switch is appended to it.

    Returns
    -------
    (numpy.ndarray, numpy.ndarray)
        The states, shape (len(t_eval), number of states), and the branch active at each time.
    """
    controller, plant = model(controller), model(plant)
    if controller.switching_events is None:
        raise ValueError(f"no continuous reference for {controller.model_name}: it declares no switching events")
    law, rhs_plant, events_for, stopped = controller.law, plant.rhs, controller.switching_events, controller.stopped_branch
    defaults = {v.name: v.start for v in plant.interface}
    params = {n: (plant_parameters or {}).get(n, defaults[n]) for n in plant.step_parameters}
    t_eval = np.asarray(t_eval, dtype=float)
    size = len(plant.states)
    out = np.empty((len(t_eval), size))
    branches = np.empty(len(t_eval), dtype=int)
    t, q = float(t_eval[0]), np.array(x0, dtype=float)
    branch = law(*q, gains).branch
    i = 0
    for _ in range(10_000):  # segments; a run with more switches than this is not a reference
        if branch == stopped:  # at the goal the robot does not move
            out[i:] = q
            branches[i:] = branch
            return out, branches
        b = branch

        def rhs(s, x):
            return rhs_plant(s, x, law(*x, gains, b, hold=True)[:2], params)

        specs = events_for(gains, b, q)
        events = []
        for fn, direction, _ in specs:
            fn.terminal, fn.direction = True, direction
            events.append(fn)
        todo = t_eval[i:]
        todo = todo[todo >= t]
        sol = solve_ivp(rhs, (t, float(t_eval[-1])), q, t_eval=todo, events=events or None,
                        rtol=rtol, atol=atol, method="DOP853")
        y = np.asarray(sol.y, dtype=float).reshape(size, -1)
        out[i:i + y.shape[1]] = y.T
        branches[i:i + y.shape[1]] = b
        i += y.shape[1]
        if sol.status == 0:
            return out, branches
        if sol.status != 1:
            raise RuntimeError(f"solve_ivp failed: {sol.message}")
        k = min((j for j, te in enumerate(sol.t_events) if len(te)), key=lambda j: sol.t_events[j][0])
        t = float(sol.t_events[k][0])
        q = np.array(sol.y_events[k][0], dtype=float)
        branch = specs[k][2](q)
        if switches is not None and branch != b:
            switches.append((t, b, branch))
        if i >= len(t_eval):
            return out, branches
    raise RuntimeError("closed_loop_reference: too many branch switches")
