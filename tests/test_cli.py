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
