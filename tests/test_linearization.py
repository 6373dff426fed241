"""``dipole-fmu linearize``: the closed loop's Jacobian from the FMUs' directional derivatives, against
the library's symbolic one and central differences of the closed loop; at the goal, the rates."""
import math

import numpy as np
import pytest
from conftest import cli_in_process

from dipole_fmu.analysis.linearization import NotDifferentiable, linearize
from dipole_fmu.analysis.loops import find_loops
from dipole_fmu.packaging.backends import BuiltinFmus
from dipole_fmu.scenario import SCENARIO_DIR, load_scenario

#: states of each shipped scenario's loop away from r = 0, the band and x1 = 0 (its start, and two more)
STATES = {"fig3_unicycle": [(0.1, 0.5, -math.pi / 2), (-0.8, 0.3, 0.4), (0.6, -0.7, 2.5)],
          "unicycle_goal_pose": [(-1.2, 0.8, 0.3), (0.4, 1.6, -1.0)],
          "unicycle_wheel_limits": [(0.3, 0.4, 0.2), (-1.0, -0.5, 1.2)],
          "fig7_brockett": [(1.0, 1.0, 1.0), (-0.7, 0.4, 2.0)],
          "brockett_x1_zero": [(0.0, 1.0, 1.0), (0.5, -1.0, 0.3)]}


def _scenario(name, fmu_dir):
    return load_scenario(SCENARIO_DIR / f"{name}.toml", BuiltinFmus(fmu_dir), backend="native", fmi=2).resolved()


def _closed_loop(loop, branch):
    """The closed loop's right-hand side on a branch, from the library (law held, plant kinematics)."""
    def f(q):
        u = loop.controller_model.law(*q, loop.gains, branch, hold=True)[:2]
        return np.asarray(loop.plant_model.rhs(0.0, q, u, loop.plant_parameters))
    return f


@pytest.mark.slow  # (Model Exchange instances of every shipped loop)
@pytest.mark.parametrize("name", sorted(STATES))
def test_linearize_is_the_symbolic_jacobian_and_the_closed_loops_derivative(fmu_dir, name):
    scenario = _scenario(name, fmu_dir)
    for state in STATES[name]:
        result = linearize(scenario, state)
        norm = np.linalg.norm(result.symbolic)
        assert np.linalg.norm(result.fmu - result.symbolic) <= 1e-10 * norm, (name, state)
        loop = find_loops(scenario)[0]
        f, q = _closed_loop(loop, result.branch), np.asarray(state, dtype=float)
        numeric = np.column_stack([(f(q + h) - f(q - h)) / 2e-6 for h in np.eye(len(q)) * 1e-6])
        assert np.linalg.norm(result.fmu - numeric) <= 1e-6 * max(norm, 1.0), (name, state, result.fmu, numeric)


@pytest.mark.slow  # (a continuous run of fig3 to 30 s)
def test_at_the_goal_there_is_no_jacobian_and_the_command_reports_the_rates(fmu_dir):
    with pytest.raises(NotDifferentiable, match="at the goal"):
        linearize(_scenario("fig3_unicycle", fmu_dir), (0.0, 0.0, 0.0))
    r = cli_in_process("linearize", "fig3_unicycle", "--at", "0,0,0", "--fmu-dir", str(fmu_dir))
    assert r.returncode == 0 and "no Jacobian at (0.0, 0.0, 0.0)" in r.stdout and "Brockett's condition" in r.stdout
    rates = {line.split("~")[0].strip(): float(line.split("exp(-")[1].split(" ")[0])
             for line in r.stdout.splitlines() if "~ exp(-" in line}
    # r like exp(-t) (u1 = tanh r), the heading like exp(-t/2), h like exp(-k t) with k = 1 (the module's notes)
    assert abs(rates["r"] - 1.0) < 0.01 and abs(rates["heading error"] - 0.5) < 0.01 and abs(rates["h"] - 1.0) < 0.01


def test_linearize_prints_the_matrix_and_refuses_a_state_of_the_wrong_size(fmu_dir):
    r = cli_in_process("linearize", "fig7_brockett", "--at", "1,1,1", "--fmu-dir", str(fmu_dir))
    assert r.returncode == 0 and "branch 0" in r.stdout and "eigenvalues: -1, -1, -2" in r.stdout, r.stdout
    r = cli_in_process("linearize", "fig7_brockett", "--at", "1,1", "--fmu-dir", str(fmu_dir))
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "--at: 2 numbers" in r.stderr, r.stderr
    r = cli_in_process("linearize", "two_robots", "--at", "0,0,0", "--fmu-dir", str(fmu_dir))
    assert r.returncode == 2 and "name one with --loop" in r.stderr, r.stderr


#: the loop of fig3 as a scenario file, with its controller, plant and extra lines given
LOOP = """name = "{name}"
[simulation]
step = 1e-3
stop_time = {stop_time}
[components.controller]
fmu = "{controller}"
parameters = {{ {gains} }}
[components.plant]
fmu = "UnicyclePlant"
parameters = {{ x0 = {x0}, y0 = {y0}, theta0 = {theta0} }}
{extra}
[[connections]]
from = "plant.x"
to = "controller.x"
[[connections]]
from = "plant.y"
to = "controller.y"
[[connections]]
from = "plant.theta"
to = "controller.theta"
[[connections]]
from = "controller.u2"
to = "plant.u2"
"""
U1_DIRECT = """[[connections]]
from = "controller.u1"
to = "plant.u1"
"""


def _loop_file(tmp_path, controller="DipoleUnicycleController", gains="", extra=U1_DIRECT, start=(0.1, 0.5, -1.5),
               stop_time=30.0, name="loop"):
    path = tmp_path / f"{name}.toml"
    path.write_text(LOOP.format(name=name, controller=controller, gains=gains, extra=extra, x0=start[0], y0=start[1],
                                theta0=start[2], stop_time=stop_time))
    return path


def test_linearize_refuses_a_loop_through_a_component_without_directional_derivatives(fmu_dir, feedthrough_fmu,
                                                                                      tmp_path):
    # u1 through a third-party gain (the Reference-FMUs' Feedthrough, gain 1, no directional derivatives):
    # its derivative was left out, and the Jacobian printed with exit 0
    import zipfile
    fmu = tmp_path / "Gain.fmu"  # (its input and output in m/s: a connection checks the units)
    with zipfile.ZipFile(feedthrough_fmu) as z, zipfile.ZipFile(fmu, "w") as out:
        for member in z.namelist():
            data = z.read(member)
            if member == "modelDescription.xml":
                text = data.decode().replace("<TypeDefinitions>", '<UnitDefinitions><Unit name="m/s"/></UnitDefinitions>'
                                             "<TypeDefinitions>", 1)
                for name in ("Float64_continuous_input", "Float64_continuous_output"):
                    head, tail = text.split(f'name="{name}"', 1)
                    text = head + f'name="{name}"' + tail.replace("<Real", '<Real unit="m/s"', 1)
                # (its other inputs made parameters: a scenario connects every input)
                data = text.replace('causality="input" variability="discrete"',
                                    'causality="parameter" variability="tunable"').encode()
            out.writestr(member, data)
    gain = (f'[components.gain]\nfmu = "{fmu}"\n[[connections]]\nfrom = "controller.u1"\n'
            'to = "gain.Float64_continuous_input"\n[[connections]]\nfrom = "gain.Float64_continuous_output"\n'
            'to = "plant.u1"\n')
    path = _loop_file(tmp_path, extra=gain)
    r = cli_in_process("linearize", path, "--at", "-0.8,0.3,0.4", "--fmu-dir", fmu_dir)
    assert r.returncode == 2 and r.stdout == "" and r.stderr.count("\n") == 1, (r.stdout, r.stderr)
    assert "component gain (it feeds plant.u1)" in r.stderr and "no directional derivatives" in r.stderr, r.stderr


def test_linearize_of_the_polar_controller_is_its_symbolic_jacobian(fmu_dir, tmp_path):
    scenario = load_scenario(_loop_file(tmp_path, "PolarUnicycleController"), BuiltinFmus(fmu_dir), backend="native",
                             fmi=2).resolved()
    loop = find_loops(scenario)[0]
    for state in [(0.5, 0.5, 0.3), (-0.8, 0.3, 0.4), (0.05, -0.1, 2.0)]:  # saturated, saturated, regular
        result = linearize(scenario, state)
        norm = np.linalg.norm(result.symbolic)
        assert np.linalg.norm(result.fmu - result.symbolic) <= 1e-10 * norm, (state, result)
        def f(q):  # (the polar law is memoryless: its branch is its formula's at each state)
            command = loop.controller_model.law(*q, loop.gains)
            assert command.branch == result.branch
            return np.asarray(loop.plant_model.rhs(0.0, q, command[:2], loop.plant_parameters))
        q = np.asarray(state)
        numeric = np.column_stack([(f(q + h) - f(q - h)) / 2e-6 for h in np.eye(3) * 1e-6])
        assert np.linalg.norm(result.fmu - numeric) <= 1e-6 * max(norm, 1.0), (state, result.fmu, numeric)
    assert {linearize(scenario, s).branch_name for s in [(0.5, 0.5, 0.3), (0.05, -0.1, 2.0)]} == {
        "speed saturated", "regular"}


def test_linearize_says_when_the_state_lies_on_a_switching_surface(fmu_dir, tmp_path):
    r = cli_in_process("linearize", "fig7_brockett", "--at", "0.01,0.6,2.2", "--fmu-dir", fmu_dir)  # x1 = band
    assert r.returncode == 0 and r.stdout.count("switching surface") == 1, r.stdout
    line = next(x for x in r.stdout.splitlines() if "switching surface" in x)
    assert "push-off (17, x1 = 0) here, regular (17, x1 != 0) a step beside it along plant.x1" in line, line
    assert "the push-off (17, x1 = 0) side's" in line
    r = cli_in_process("linearize", "fig7_brockett", "--at", "0.0099,0.6,2.2", "--fmu-dir", fmu_dir)
    assert r.returncode == 0 and "switching surface" not in r.stdout, r.stdout
    # |D| = epsilon exactly (epsilon set to |D| at the state): the band here, the regular branch beside it
    from dipole_fmu.core.unicycle import UnicycleGains, unicycle_geometry
    state = (-0.8, 0.3, 1.2)  # (D = -0.657)
    d = abs(unicycle_geometry(*state, UnicycleGains())[4])
    path = _loop_file(tmp_path, gains=f"epsilon = {d!r}, epsilon_exit = {2 * d!r}")
    result = linearize(load_scenario(path, BuiltinFmus(fmu_dir), backend="native", fmi=2).resolved(), state)
    assert result.branch_name == "band (13, lower)" and {b for _, b in result.across} == {"regular (12)"}, result
    assert not linearize(_scenario("fig3_unicycle", fmu_dir), state).across


def test_linearize_takes_negative_coordinates_after_at(fmu_dir):
    r = cli_in_process("linearize", "fig7_brockett", "--at", "-0.8,0.6,2.2", "--fmu-dir", fmu_dir)
    assert r.returncode == 0 and "at (-0.8, 0.6, 2.2)" in r.stdout, (r.stdout, r.stderr)
    r = cli_in_process("linearize", "fig7_brockett", "--at", "-1e-1,-2,-3", "--fmu-dir", fmu_dir)
    assert r.returncode == 0 and "at (-0.1, -2.0, -3.0)" in r.stdout, (r.stdout, r.stderr)


def test_the_rates_at_the_goal_are_fitted_near_it_only():
    # r falls like exp(-t); the heading error lies in [1e-7, 1e-2] far from the goal too (decaying at 0.1
    # there), and like exp(-t/2) once r <= 1e-2: the heading rate is the one near the goal
    from dipole_fmu.analysis.linearization import convergence_rates
    from dipole_fmu.analysis.loops import Loop
    from dipole_fmu.fmu.controllers import UnicycleControllerModel
    from dipole_fmu.fmu.plants import UnicyclePlantModel
    loop = Loop("controller", "plant", UnicycleControllerModel, UnicyclePlantModel, None, (0.0, 0.0, 0.0),
                ("plant.x", "plant.y", "plant.theta"), (0.0, 0.0, 0.0), {})
    t = np.linspace(0.0, 16.0, 16001)
    r = np.exp(-t)
    arrival = np.log(100.0)  # (r = 1e-2)
    far = 5e-3 * np.exp(-0.1 * t)
    heading = np.where(t < arrival, far, 5e-3 * np.exp(-0.1 * arrival) * np.exp(-0.5 * (t - arrival)))
    rates = {rate.name: rate for rate in convergence_rates(t, {"plant.x": r, "plant.y": 0 * t, "plant.theta": heading},
                                                           loop)}
    assert abs(rates["heading error"].rate - 0.5) < 1e-6 and rates["heading error"].start >= arrival - 1e-3
    assert abs(rates["r"].rate - 1.0) < 1e-6
