"""dipole_fmu.testing and the pytest plugin: a user's test file, the assertions, ``dipole-fmu compare``."""
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import cli_in_process

from dipole_fmu.sim.reading import Results
from dipole_fmu.testing import (CosimAssertionError, assert_converges, assert_matches_reference, assert_order,
                                compare_with_reference, run_cosim)

ROOT = Path(__file__).parents[1]
EXAMPLE = ROOT / "docs" / "examples" / "test_my_loop.py"


def _example():
    """The example test file the testing page shows (it includes the file itself)."""
    assert "```{literalinclude} examples/test_my_loop.py" in (ROOT / "docs" / "testing.md").read_text()
    return EXAMPLE.read_text()


@pytest.mark.slow  # (over 5 s)
def test_a_users_test_file_passes_and_a_changed_gain_fails_naming_the_variable_and_time(fmi3_dir, tmp_path, pytester):
    reference = run_cosim("fig3_unicycle", fmi3_dir, tmp_path / "reference", backend="native")
    pytester.path.joinpath("fig3_reference.csv").write_bytes((reference.out_dir / "results.csv").read_bytes())
    pytester.makepyfile(test_my_loop=_example())
    result = pytester.runpytest("-q", "-p", "no:cacheprovider")
    result.assert_outcomes(passed=3)
    pytester.makepyfile(test_my_loop=_example().replace("GAIN = 1.0 ", "GAIN = 1.2 "))
    result = pytester.runpytest("-q", "-p", "no:cacheprovider")
    result.assert_outcomes(passed=1, failed=2)
    result.stdout.fnmatch_lines(["*CosimAssertionError: controller.u2 leaves the band at t=0: 1.4785624610257*",
                                 "*also outside: plant.x (from t=0.001)*"])


def test_the_plugin_is_loaded_and_imports_nothing_heavy():
    code = ("import sys, dipole_fmu.pytest_plugin; "
            "print(sorted(m for m in ('numpy', 'fmpy', 'dipole_fmu.sim', 'dipole_fmu.testing', 'dipole_fmu.packaging') "
            "if m in sys.modules))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert r.stdout.strip() == "[]"
    from importlib.metadata import entry_points
    assert [e.value for e in entry_points(group="pytest11") if e.name == "dipole_fmu"] == ["dipole_fmu.pytest_plugin"]


def test_without_a_c_compiler_the_fixtures_skip_with_that_reason(pytester, monkeypatch):
    pytester.makepyfile(test_x="def test_loop(cosim):\n    cosim('fig3_unicycle')\n")
    monkeypatch.setenv("PATH", str(pytester.path / "no-bin"))
    result = pytester.runpytest("-rs", "-p", "no:cacheprovider")
    result.assert_outcomes(skipped=1)
    result.stdout.fnmatch_lines(["*no C compiler (gcc or cc) here*"])


def test_a_bad_marker_is_a_usage_error(pytester):
    pytester.makepyfile(test_x="import pytest\n@pytest.mark.dipole_fmu(backend='rust')\n"
                               "def test_loop(dipole_fmus):\n    pass\n")
    result = pytester.runpytest("-p", "no:cacheprovider")
    assert result.ret != 0
    assert "the backend is one of python, native" in result.stdout.str() + result.stderr.str()


def _results(time, **columns):
    return Results(np.asarray(time, float), {k: np.asarray(v, float) for k, v in columns.items()}, 1)


def test_the_pointwise_check_names_the_first_variable_to_leave_the_band_and_when():
    t = np.arange(0.0, 1.0001, 0.1)
    ref = _results(t, a=np.sin(t), b=np.cos(t))
    assert compare_with_reference(ref, ref).ok
    shifted = np.cos(t)
    shifted[7:] += 1e-6
    bad = _results(t, a=np.sin(t) + np.where(t > 0.85, 1e-3, 0.0), b=shifted)
    c = compare_with_reference(bad, ref, rtol=1e-9, atol=1e-9)
    assert not c.ok and c.variable == "b" and c.first_time == pytest.approx(0.7) and c.failing["a"] == pytest.approx(0.9)
    assert c.verdict.startswith("b leaves the band at t=0.7: ") and "also outside: a (from t=0.9)" in c.verdict
    assert compare_with_reference(bad, ref, rtol=1e-9, atol=2e-3).ok
    with pytest.raises(CosimAssertionError, match=r"^b leaves the band at t=0.7"):
        assert_matches_reference(bad, ref, rtol=1e-9, atol=1e-9)
    # a result that stops early is named after its last matching row; a band failure before it comes first
    short = _results(t[:5], a=np.sin(t[:5]), b=np.cos(t[:5]))
    c = compare_with_reference(short, ref)
    assert not c.ok and "the result has no row at the reference's t=0.5" in c.verdict
    assert not compare_with_reference(_results(t, a=np.sin(t)), ref, variables=["b"]).ok  # b missing: named
    with_nan = np.sin(t)
    with_nan[3] = np.nan
    assert compare_with_reference(_results(t, a=with_nan, b=np.cos(t)), ref).first_time == t[3]  # outside any band


def test_the_band_check_is_fmpys():
    t = np.linspace(0.0, 1.0, 101)
    ref = _results(t, a=np.sin(t))
    between = np.linspace(0.0, 1.0, 1001)[:-1] + 5e-4  # none of the reference's times
    other = _results(between, a=np.sin(between))
    assert compare_with_reference(other, ref, method="band").ok  # other time points are fine for the band
    assert "no row at any of the reference's times" in compare_with_reference(other, ref).verdict
    off = _results(t, a=np.sin(t) + np.where(t > 0.5, 0.2, 0.0))
    c = compare_with_reference(off, ref, method="band")
    assert not c.ok and c.variable == "a" and 0.5 < c.first_time < 0.6


def test_assert_order_fits_the_slope_and_says_what_it_found():
    steps = [0.1, 0.05, 0.025]
    assert assert_order([2 * h ** 2 for h in steps], steps, 2) == pytest.approx(2.0)
    with pytest.raises(CosimAssertionError, match=r"observed order 1.000, expected 2 \+- 0.1 \(h=0.1: 0.3"):
        assert_order([3 * h for h in steps], steps, 2)
    with pytest.raises(ValueError, match="an error of 0 has no logarithm"):
        assert_order([0.0, 1.0], [0.1, 0.2], 1)


def test_assert_converges_on_given_states_and_on_the_scenarios_goal(fmi3_dir, tmp_path):
    t = np.linspace(0.0, 10.0, 101)
    r = _results(t, x=np.exp(-t), y=0 * t)
    assert assert_converges(r, tol=1e-2, within=5.0, state=["x", "y"], goal=[0.0, 0.0]) == pytest.approx(4.7)
    with pytest.raises(CosimAssertionError, match=r"stays within 0.0001 of the goal only from t=9.3, later than 5 s"):
        assert_converges(r, tol=1e-4, within=5.0, state=["x", "y"], goal=[0.0, 0.0])
    with pytest.raises(CosimAssertionError, match=r"never comes within 1e-06 .*closest 4.54e-05 at t=10"):
        assert_converges(r, tol=1e-6, within=5.0, state=["x", "y"], goal=[0.0, 0.0])
    result = run_cosim("fig3_unicycle", fmi3_dir, tmp_path / "fig3", backend="native", fmi=3)
    assert assert_converges(result, tol=1e-3, within=7.0) == pytest.approx(result.summary["goal"]["time_to_tolerance"])
    with pytest.raises(CosimAssertionError, match=r"heading within 0.01 rad \(or opposite\)"):
        assert_converges(result, tol=1e-3, within=7.0, heading_tol=0.01)


def test_compare_on_the_command_line(fmi3_dir, tmp_path, saved_figures):
    cli = str(Path(sys.executable).with_name("dipole-fmu"))
    a = run_cosim("fig7_brockett", fmi3_dir, tmp_path / "a", backend="native")
    b = run_cosim("fig7_brockett", fmi3_dir, tmp_path / "b", backend="native", sets={"controller.k": 2.5})
    ra, rb = str(a.out_dir / "results.csv"), str(b.out_dir / "results.csv")
    r = subprocess.run([cli, "compare", ra, ra], capture_output=True, text=True)
    assert r.returncode == 0 and r.stdout.startswith("match: "), r.stdout + r.stderr
    r = cli_in_process("compare", rb, ra, "--figure", tmp_path / "worst.png")
    assert r.returncode == 1 and r.stdout.startswith("MISMATCH: controller.") and "leaves the band at t=" in r.stdout
    # the figure draws the worst variable of both runs, their difference and where it leaves the band
    name = r.stdout.split()[1].rstrip(":")
    first = float(r.stdout.split("leaves the band at t=")[1].split()[0].rstrip(",;:"))
    top, bottom = saved_figures["worst.png"].axes
    lines = {line.get_label(): line for line in top.get_lines()}
    assert top.get_ylabel().startswith(f"{name} (") and np.array_equal(lines["result"].get_ydata(), b.columns[name])
    assert np.array_equal(lines["reference"].get_ydata(), a.columns[name])
    difference, marked = bottom.get_lines()[0], bottom.get_lines()[1]
    within = a.time <= b.time[-1]  # at the reference's times the result spans
    assert np.array_equal(difference.get_xdata(), a.time[within])
    assert np.allclose(difference.get_ydata(), np.interp(a.time[within], b.time, b.columns[name])
                       - a.columns[name][within], rtol=0, atol=1e-12)
    assert marked.get_xdata()[0] == pytest.approx(first, rel=1e-3)
    from matplotlib.image import imread
    assert imread(tmp_path / "worst.png").shape == (640, 800, 4)  # the PNG written, 8 x 6.4 in at 100 dpi
    r = subprocess.run([cli, "compare", str(tmp_path / "none.csv"), ra], capture_output=True, text=True)
    assert r.returncode == 2 and r.stderr.strip() == f"dipole-fmu: error: {tmp_path / 'none.csv'}: no such result file"
    (tmp_path / "bad.csv").write_text("time,x\n0,zero\n")
    r = subprocess.run([cli, "compare", str(tmp_path / "bad.csv"), ra], capture_output=True, text=True)
    assert r.returncode == 2 and "bad.csv: not a result file" in r.stderr and r.stderr.count("\n") == 1


def test_cosim_runs_a_scenario_given_as_a_dict_and_names_it_in_errors(fmi3_dir, tmp_path):
    import tomllib
    from dipole_fmu.scenario import SCENARIO_DIR, ScenarioError
    raw = tomllib.loads((SCENARIO_DIR / "fig7_brockett.toml").read_text())
    raw["simulation"]["stop_time"] = 2.0
    result = run_cosim(raw, fmi3_dir, tmp_path / "dict", backend="native", fmi=3)
    assert result.time[-1] == 2.0 and result["plant.x1"].shape == result.time.shape
    assert result.summary["status"] in ("not converged", "goal reached")
    with pytest.raises(KeyError, match="'plant.q' was not recorded; the result has: plant.x1"):
        result["plant.q"]
    raw["components"]["plant"]["parameters"] = {"nonsense": 1.0}
    with pytest.raises(ScenarioError, match=r"scenario.toml: components.plant.parameters.nonsense: unknown variable"):
        run_cosim(raw, fmi3_dir, tmp_path / "bad", backend="native")


def _csv(path, header, rows, newline=True):
    lines = [",".join(repr(float(v)) for v in r) for r in rows]
    path.write_text(",".join(header) + "\n" + "\n".join(lines) + ("\n" if newline else ""))
    return str(path)


def test_compare_refuses_invalid_tolerances_and_never_matches_what_differs():
    t = np.linspace(0.0, 1.0, 11)
    ref = _results(t, **{f"v{i}": np.sin(t + i) for i in range(8)})
    scaled = _results(t, **{f"v{i}": np.sin(t + i) * (1.5 if i == 3 else 1.0) for i in range(8)})
    for rtol, atol in ((np.nan, 1e-12), (1e-9, np.nan), (-1.0, 1e-12), (0.0, -1.0), (np.inf, 0.0)):
        with pytest.raises(ValueError, match="must be a finite number >= 0"):
            compare_with_reference(scaled, ref, rtol=rtol, atol=atol)
    assert not compare_with_reference(scaled, ref, rtol=0.0, atol=0.0).ok  # both 0: equality
    assert compare_with_reference(ref, ref, rtol=0.0, atol=0.0).ok
    one = _results(t, v0=np.sin(t))  # 1 of the reference's 8 variables
    c = compare_with_reference(one, ref)
    assert not c.ok and c.verdict.startswith("the result lacks 7 of the 8 variables compared: v1, v2")
    inf = _results(t, a=np.where(t > 0.5, np.inf, t), b=np.full(11, np.nan))
    assert compare_with_reference(inf, inf).ok  # the same infinities and nans
    for got in (np.where(t > 0.5, 1e308, t), np.where(t > 0.5, -np.inf, t), np.where(t > 0.5, np.nan, t)):
        c = compare_with_reference(_results(t, a=got, b=np.full(11, np.nan)), inf, rtol=1.0, atol=1.0)
        assert not c.ok and c.variable == "a" and c.first_time == pytest.approx(0.6), got
    assert not compare_with_reference(_results(t, a=np.where(t > 0.5, np.inf, t), b=t), inf).ok  # nan wanted
    empty = _results(np.empty(0), **{f"v{i}": np.empty(0) for i in range(8)})
    assert compare_with_reference(empty, ref).verdict == "the result has no rows"


@pytest.mark.slow  # (over 5 s)
def test_compare_on_the_command_line_refuses_bad_input_in_one_line(tmp_path):
    cli = str(Path(sys.executable).with_name("dipole-fmu"))
    t = np.linspace(0.0, 1.0, 5)
    ref = _csv(tmp_path / "ref.csv", ["time", "x", "u2"], [(a, np.sin(a), np.cos(a)) for a in t])
    off = _csv(tmp_path / "off.csv", ["time", "x", "u2"], [(a, np.sin(a), 1.5 * np.cos(a)) for a in t])

    def run(*args):
        return subprocess.run([cli, "compare", *map(str, args)], capture_output=True, text=True, cwd=tmp_path)
    for tol in (["--rtol", "nan"], ["--atol", "nan"], ["--rtol", "-1"], ["--atol", "-1", "--rtol", "0"]):
        r = run(off, ref, *tol)
        assert r.returncode == 2 and "must be a finite number >= 0" in r.stderr and r.stderr.count("\n") == 1, tol
    r = run(off, ref, "--figure", tmp_path)  # a folder: not DIR.png beside it
    assert r.returncode == 2 and "is a directory" in r.stderr and not (tmp_path.parent / f"{tmp_path.name}.png").exists()
    for figure, said in (("x.xyz", "no image format 'xyz'"), ("/dev/full", "no image format ''"),
                         ("missing/x.png", "does not exist")):
        r = run(off, ref, "--figure", figure)
        assert r.returncode == 2 and said in r.stderr and r.stderr.count("\n") == 1, (figure, r.stderr)
    header = tmp_path / "header.csv"
    header.write_text("time,x,u2\n")
    r = run(header, ref)
    assert r.returncode == 2 and "header.csv: no rows" in r.stderr, r.stderr
    import pyarrow as pa
    import pyarrow.parquet as pq
    strings = tmp_path / "strings.parquet"
    pq.write_table(pa.table({"time": t, "x": [str(v) for v in t], "u2": np.cos(t)}), strings)
    r = run(strings, ref)
    assert r.returncode == 2 and "column x holds no numbers" in r.stderr and "MISMATCH" not in r.stdout, r.stderr
    # a CSV without its final newline keeps its last row
    last = _csv(tmp_path / "last.csv", ["time", "x", "u2"], [(a, np.sin(a), np.cos(a)) for a in t], newline=False)
    r = run(last, ref)
    assert r.returncode == 0 and "at all 5 reference times" in r.stdout, r.stdout + r.stderr
    # a figure that cannot be written (a full disk): a mismatch stays exit 1, a match is no success
    from dipole_fmu import cli
    from dipole_fmu.analysis import plots

    def full(path, *args):
        raise OSError(28, "No space left on device")
    with pytest.MonkeyPatch.context() as m:
        m.setattr(plots, "plot_comparison_variable", full)
        assert cli.main(["compare", off, ref, "--figure", str(tmp_path / "f.png")]) == 1
        assert cli.main(["compare", ref, ref, "--figure", str(tmp_path / "f.png")]) == 2


def test_compare_refuses_a_reference_it_cannot_align_by_time_naming_the_file_and_the_column(tmp_path):
    t = np.linspace(0.0, 1.0, 11)
    result = _csv(tmp_path / "result.csv", ["time", "plant.x", "plant.y"], [(a, np.sin(a), np.cos(a)) for a in t])
    # time second, every plant.x changed to 2x + 7: was "match" (plant.x taken for the time and dropped)
    swapped = _csv(tmp_path / "swapped.csv", ["plant.x", "time", "plant.y"],
                   [(2 * np.sin(a) + 7, a, np.cos(a)) for a in t])
    for args in ((result, swapped), (swapped, result)):
        r = cli_in_process("compare", *args)
        assert r.returncode == 2 and r.stdout == "" and r.stderr.count("\n") == 1, (r.stdout, r.stderr)
        assert f"{swapped}: not a result file" in r.stderr and "first column is 'plant.x', not time" in r.stderr
    back = _csv(tmp_path / "back.csv", ["time", "plant.x", "plant.y"], [(a, 0.0, 0.0) for a in (0.0, 0.2, 0.1)])
    r = cli_in_process("compare", result, back)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and f"{back}: its rows cannot be aligned by time: its time " \
        "decreases from 0.2 to 0.1" in r.stderr, r.stderr
    with pytest.raises(ValueError, match="the reference's rows cannot be aligned by time"):
        compare_with_reference(_results(t, x=t), _results(t[::-1], x=t))


def test_compare_keeps_its_verdict_whatever_the_figure_can_draw(tmp_path, saved_figures, monkeypatch):
    import warnings
    big = _csv(tmp_path / "big.csv", ["time", "a"], [(0, 1.7e308), (1, -1.7e308), (2, 1e308)])
    other = _csv(tmp_path / "other.csv", ["time", "a"], [(0, 1.79e308), (1, -1.79e308), (2, -1e308)])
    figure = tmp_path / "f.png"
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # (numpy's overflow warnings were printed)
        # was: "match", then exit 2 because the figure could not be drawn ("arange: cannot compute length")
        r = cli_in_process("compare", big, other, "--atol", "1e308", "--rtol", "1e308", "--figure", figure)
        assert r.returncode == 0 and r.stdout.startswith("match: ") and "every value equal" not in r.stdout, r
        assert r.stderr == f"dipole-fmu: warning: {figure}: 9 values beyond +-1e+300 drawn at +-1e+300\n", r.stderr
        top, bottom = saved_figures["f.png"].axes
        assert max(abs(v) for line in top.get_lines() for v in line.get_ydata()) == 1e300
        for args, code in (((big, big), 0), ((big, other), 1), ((big, other, "--atol", "1e307", "--rtol", "0"), 1)):
            r = cli_in_process("compare", *args, "--figure", figure)
            assert r.returncode == code and "beyond +-1e+300" in r.stderr and r.stderr.count("\n") == 1, (args, r)
        # a figure matplotlib cannot draw at all (times near the largest double, its axis overflows; drawing
        # fails in any other way): skipped in one line, the verdict kept
        far = _csv(tmp_path / "far.csv", ["time", "a"], [(-1.7e308, 1.0), (1.7e308, 2.0)])
        r = cli_in_process("compare", far, far, "--figure", figure)
        assert r.returncode == 0 and r.stdout.startswith("match: ") and r.stderr.count("\n") == 1, r
        assert "no figure (matplotlib cannot draw these values" in r.stderr, r.stderr
        from matplotlib.figure import Figure

        def cannot(self, *args, **kwargs):
            raise ValueError("arange: cannot compute length")
        monkeypatch.setattr(Figure, "savefig", cannot)
        for args, code in (((big, big), 0), ((big, other), 1)):
            r = cli_in_process("compare", *args, "--figure", figure)
            assert r.returncode == code and r.stderr.count("\n") == 1 and "no figure (matplotlib cannot draw these " \
                "values: ValueError: arange: cannot compute length)" in r.stderr, (args, r)


@pytest.mark.parametrize("marker,want", [
    (dict(fmi=0), None), (dict(backend=""), None), (dict(fmi=False), None), (dict(fmi=3.5), None),
    (dict(fmi="3"), ("native", 3)), (dict(fmi="2.0"), ("native", 2)), (dict(fmi=3, backend="python"), ("python", 3)),
    ({}, ("native", 2))])
def test_the_marker_takes_its_values_as_given(marker, want):
    from types import SimpleNamespace
    from dipole_fmu.pytest_plugin import _choice
    mark = pytest.mark.dipole_fmu(**marker).mark
    request = SimpleNamespace(node=SimpleNamespace(nodeid="t.py::test", get_closest_marker=lambda name: mark),
                              config=SimpleNamespace(getoption=lambda name: None))
    if want is None:  # a falsy value is refused, not replaced by the default
        with pytest.raises(pytest.UsageError, match="the FMI version 2 or 3|the backend is one of"):
            _choice(request)
    else:
        assert _choice(request) == want
