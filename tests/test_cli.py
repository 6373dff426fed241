"""The dipole-fmu command line."""
import subprocess
import sys

from fmpy.validation import validate_fmu


def _cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "dipole_fmu.cli", *args], capture_output=True, text=True, cwd=cwd)


def test_build_writes_valid_fmus(tmp_path):
    r = _cli("build", "--out", str(tmp_path / "fmus"), "--fmu", "BrockettPlant", "--fmu", "UnicyclePlant")
    assert r.returncode == 0, r.stderr
    built = sorted(p.name for p in (tmp_path / "fmus").iterdir())
    assert built == ["BrockettPlant.fmu", "UnicyclePlant.fmu"]
    assert all(validate_fmu(str(p)) == [] for p in (tmp_path / "fmus").iterdir())


def test_build_native_writes_valid_fmus_into_native(tmp_path):
    r = _cli("build", "--backend", "native", "--out", str(tmp_path / "fmus"), "--fmu", "DipoleBrockettController")
    assert r.returncode == 0, r.stderr
    built = tmp_path / "fmus" / "native" / "DipoleBrockettController.fmu"
    assert r.stdout.splitlines()[0] == f"built {built}" and validate_fmu(str(built)) == []
    assert all(line.startswith(("built ", "skipped DipoleBrockettController for ")) for line in r.stdout.splitlines())


def test_unknown_fmu_is_one_line_and_exit_2(tmp_path):
    r = _cli("build", "--out", str(tmp_path), "--fmu", "Nope")
    assert r.returncode == 2
    assert r.stderr.count("\n") == 1 and "Nope" in r.stderr and "Traceback" not in r.stderr


def test_every_subpackage_is_installed():
    """pyproject.toml lists packages explicitly: a new subpackage must be added there."""
    import tomllib
    from pathlib import Path
    root = Path(__file__).parents[1]
    listed = set(tomllib.loads((root / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    found = {"dipole_fmu" + ("." + ".".join(p.parent.relative_to(root / "dipole_fmu").parts) if p.parent != root / "dipole_fmu" else "")
             for p in (root / "dipole_fmu").rglob("__init__.py")}
    assert found <= listed, found - listed


def test_version():
    from dipole_fmu import __version__
    r = _cli("--version")
    assert r.returncode == 0 and r.stdout.strip() == f"dipole-fmu {__version__}"


def test_build_without_a_c_compiler_is_one_line(tmp_path):
    import os
    env = dict(os.environ, PATH=str(tmp_path / "empty"))  # no gcc, no cc
    r = subprocess.run([sys.executable, "-m", "dipole_fmu.cli", "build", "--out", str(tmp_path / "f"),
                        "--fmu", "UnicyclePlant"], capture_output=True, text=True, env=env)
    assert r.returncode == 1 and r.stderr.count("\n") == 1, r.stderr
    assert "dipole-fmu: build error: no C compiler found" in r.stderr and "apt-get install gcc" in r.stderr
    assert not (tmp_path / "f" / "UnicyclePlant.fmu").exists()


def test_unknown_scenario_lists_the_shipped_ones(tmp_path):
    r = _cli("run", "fig3", cwd=tmp_path)
    assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
    assert "no such scenario file" in r.stderr and "shipped scenarios: brockett_x1_zero, fig3_unicycle" in r.stderr
