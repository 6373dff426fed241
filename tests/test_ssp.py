"""SSP archives: what is read from them (inside the archive only, within limits), parameter files,
bad values, archives of other tools, and export onto its own inputs or with clashing names."""
import re
import subprocess
import sys
import zipfile

import pytest
from conftest import cli_in_process

from dipole_fmu.scenario import ScenarioError, find_scenario, load_scenario
from dipole_fmu.scenario.ssp import MAX_SSD_BYTES, SSD, read_ssp
from dipole_fmu.scenario.ssp_export import export_ssp


@pytest.fixture(scope="module")
def fig3_ssp(fmu_dir, tmp_path_factory):
    return export_ssp(load_scenario(find_scenario("fig3_unicycle"), fmu_dir), tmp_path_factory.mktemp("ssp") / "fig3.ssp")


def rewritten(ssp, target, edit_ssd=lambda text: text, extra=None, drop=()):
    """A copy of an SSP archive with its SSD edited (text -> text) and members added or dropped."""
    with zipfile.ZipFile(ssp) as zin, zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            if item.filename in drop:
                continue
            data = zin.read(item)
            if item.filename == SSD:
                data = edit_ssd(data.decode()).encode()
            zout.writestr(item, data)
        for name, data in (extra or {}).items():
            zout.writestr(name, data)
    return target


def _cli(*args, cwd):
    return cli_in_process(*args, cwd=cwd)


@pytest.mark.parametrize("source", ["../../UnicyclePlant.fmu", "/tmp/UnicyclePlant.fmu", "resources/../../x.fmu"])
def test_an_fmu_from_outside_the_archive_is_refused(fig3_ssp, fmu_dir, tmp_path, source):
    ssp = rewritten(fig3_ssp, tmp_path / "evil.ssp", lambda t: t.replace('source="resources/UnicyclePlant.fmu"',
                                                                          f'source="{source}"'))
    with pytest.raises(ScenarioError, match="outside the archive.*--allow-external-fmus"):
        load_scenario(ssp, fmu_dir)


def test_an_outside_fmu_is_loaded_only_when_allowed(fig3_ssp, fmu_dir, tmp_path):
    ssp = rewritten(fig3_ssp, tmp_path / "ext.ssp", lambda t: t.replace('source="resources/UnicyclePlant.fmu"',
                                                                         f'source="{fmu_dir / "UnicyclePlant.fmu"}"'))
    scenario = load_scenario(ssp, fmu_dir, allow_external_fmus=True)
    assert scenario.component("plant").fmu == fmu_dir / "UnicyclePlant.fmu"
    r = _cli("run", str(ssp), "--allow-external-fmus", "--stop-time", "0.2", "--out", str(tmp_path / "o"),
             "--fmu-dir", str(fmu_dir), cwd=tmp_path)
    assert r.returncode == 3, r.stderr  # ran (the goal is not reached in 0.2 s)


def test_only_what_the_ssd_references_is_extracted_within_limits(fig3_ssp, tmp_path):
    bomb = rewritten(fig3_ssp, tmp_path / "bomb.ssp", extra={"resources/unused.bin": b"\0" * (64 << 20)})
    raw = read_ssp(bomb)  # the unused 64 MB member is never extracted
    folder = next(iter(raw["components"].values()))["fmu"].rsplit("/resources/", 1)[0]
    extracted = sorted(p.relative_to(folder).as_posix() for p in __import__("pathlib").Path(folder).rglob("*")
                       if p.is_file())
    assert extracted == ["resources/DipoleUnicycleController.fmu", "resources/UnicyclePlant.fmu"]
    big = rewritten(fig3_ssp, tmp_path / "big.ssp", lambda t: t.replace("<ssd:System", "<!--" + " " * MAX_SSD_BYTES
                                                                       + "--><ssd:System", 1))
    with pytest.raises(Exception, match="SystemStructure.ssd is .* bytes, more than"):
        read_ssp(big)


def test_a_failed_read_leaves_no_extraction_behind(fig3_ssp, tmp_path, monkeypatch):
    import tempfile
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path / "tmp"))
    (tmp_path / "tmp").mkdir()
    bad = rewritten(fig3_ssp, tmp_path / "bad.ssp", lambda t: t.replace('value="1.0"', 'value="fast"', 1))
    with pytest.raises(Exception, match="expected a number, got 'fast'"):
        read_ssp(bad)
    assert list((tmp_path / "tmp").iterdir()) == []


def test_the_extraction_of_a_process_killed_after_reading_an_ssp_is_removed_by_the_next(fig3_ssp, tmp_path):
    # a sweep or a run killed (SIGKILL, or SIGTERM before its handlers) left dipole_fmu_ssp_* for
    # ever: its name said no process; now it names its process, and the next one removes it
    import os
    import signal
    from dipole_fmu.sim import loaded
    code = ("import os, sys; from dipole_fmu.scenario.ssp import read_ssp; read_ssp(sys.argv[1]); "
            "print(os.getpid(), flush=True); os.kill(os.getpid(), 9)")
    env = {**os.environ, "TMPDIR": str(tmp_path)}
    r = subprocess.run([sys.executable, "-c", code, str(fig3_ssp)], capture_output=True, text=True, env=env)
    assert r.returncode == -signal.SIGKILL, r.stderr
    left = [p.name for p in tmp_path.iterdir() if p.name.startswith("dipole_fmu_ssp_")]
    assert len(left) == 1 and left[0].startswith(f"dipole_fmu_ssp_{r.stdout.strip()}_"), left
    code = "from dipole_fmu.sim.loaded import remove_orphaned_extractions; print(remove_orphaned_extractions())"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True)
    assert r.stdout.strip() == "1" and not [p for p in tmp_path.iterdir() if p.name.startswith("dipole_fmu_ssp_")]
    assert loaded.SSP_PREFIX == "dipole_fmu_ssp_"


@pytest.mark.parametrize("edit,message", [
    (lambda t: t.replace('value="1.0"', 'value="fast"', 1), "parameter controller.k: expected a number, got 'fast'"),
    (lambda t: t.replace('<ssv:Integer value="0"', '<ssv:Integer value="0.5"', 1),
     "parameter controller.heading_mode: expected an Integer, got '0.5'"),
    (lambda t: t.replace('stopTime="30.0"', 'stopTime="soon"'), "ssd:DefaultExperiment stopTime: expected a number"),
    (lambda t: t.replace('startElement="plant" ', "", 1), "connection 0: no startElement"),
    (lambda t: t.replace('name="plant" source', 'name="controller" source'), "component name 'controller' is used twice"),
])
def test_bad_ssp_values_are_one_line_errors(fig3_ssp, fmu_dir, tmp_path, edit, message):
    ssp = rewritten(fig3_ssp, tmp_path / "bad.ssp", edit)
    r = _cli("run", str(ssp), "--fmu-dir", str(fmu_dir), cwd=tmp_path)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "Traceback" not in r.stderr, r.stderr
    assert message in r.stderr, r.stderr


def test_parameter_files_are_read(fig3_ssp, fmu_dir, tmp_path):
    # the controller's parameters moved into resources/controller.ssv (ssd:ParameterBinding source)
    def to_file(text):
        block = re.search(r"<ssd:ParameterBinding>.*?</ssd:ParameterBinding>", text, re.S).group(0)
        text = text.replace(block, '<ssd:ParameterBinding source="resources/controller.ssv" />', 1)
        # (the plant's inputs' start values were consistent with k = 1.0, not 2.5: refused, so gone)
        return re.sub(r'<ssv:Parameter name="u[12]">.*?</ssv:Parameter>', "", text, flags=re.S)
    with zipfile.ZipFile(fig3_ssp) as z:
        ssd = z.read(SSD).decode()
    pset = re.search(r"<ssv:ParameterSet .*?</ssv:ParameterSet>", ssd, re.S).group(0).replace("k = 1.0", "")
    ssv = ('<?xml version="1.0"?>\n' + pset.replace("<ssv:ParameterSet ", '<ssv:ParameterSet xmlns:ssv='
           '"http://ssp-standard.org/SSP1/SystemStructureParameterValues" ', 1).replace('value="1.0"', 'value="2.5"', 1))
    ssp = rewritten(fig3_ssp, tmp_path / "ssv.ssp", to_file, extra={"resources/controller.ssv": ssv.encode()})
    scenario = load_scenario(ssp, fmu_dir)
    assert scenario.component("controller").start_values["k"] == 2.5


def test_parameter_mappings_are_refused_not_ignored(fig3_ssp, fmu_dir, tmp_path):
    ssp = rewritten(fig3_ssp, tmp_path / "ssm.ssp", lambda t: t.replace(
        "</ssd:ParameterValues>", '</ssd:ParameterValues><ssd:ParameterMapping source="resources/m.ssm" />', 1))
    with pytest.raises(ScenarioError, match="parameter mappings .ssm. are not supported"):
        load_scenario(ssp, fmu_dir)


def test_an_ssp_of_another_tool_runs_with_step(fig3_ssp, fmu_dir, tmp_path):
    ssp = rewritten(fig3_ssp, tmp_path / "plain.ssp", lambda t: re.sub(
        r'<ssc:Annotation type="org.dipole-fmu.run">.*?</ssc:Annotation>', "", t, flags=re.S))
    r = _cli("run", str(ssp), "--fmu-dir", str(fmu_dir), cwd=tmp_path)
    assert r.returncode == 2 and "simulation.step: missing" in r.stderr and "give --step" in r.stderr, r.stderr
    r = _cli("run", str(ssp), "--step", "0.01", "--stop-time", "0.5", "--out", str(tmp_path / "o"),
             "--fmu-dir", str(fmu_dir), cwd=tmp_path)
    assert r.returncode == 0, r.stderr  # no stop condition: completed


def test_export_onto_one_of_its_own_fmus_is_refused(fmu_dir, tmp_path):
    import shutil
    fmus = tmp_path / "fmus"
    shutil.copytree(fmu_dir, fmus)
    own = fmus / "native" / "UnicyclePlant.fmu"  # (native: the default backend)
    before = own.read_bytes()
    r = _cli("export-ssp", "fig3_unicycle", "-o", str(own), "--fmu-dir", str(fmus), cwd=tmp_path)
    assert r.returncode == 2 and "is the FMU of component plant" in r.stderr, r.stderr
    assert own.read_bytes() == before
    assert sorted(p.name for p in fmus.iterdir()) == sorted(p.name for p in fmu_dir.iterdir())


def test_different_fmus_with_one_file_name_stay_apart(fmu_dir, tmp_path):
    import dataclasses
    import shutil
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    # two different FMUs, both named plant.fmu, and one FMU used by two components
    shutil.copy(fmu_dir / "UnicyclePlant.fmu", tmp_path / "a" / "plant.fmu")
    shutil.copy(fmu_dir / "DipoleUnicycleController.fmu", tmp_path / "b" / "plant.fmu")
    scenario = load_scenario(find_scenario("two_robots"), fmu_dir)
    comps = [dataclasses.replace(c, fmu=tmp_path / ("b" if c.name.startswith("controller") else "a") / "plant.fmu")
             for c in scenario.components]
    ssp = export_ssp(dataclasses.replace(scenario, components=comps), tmp_path / "two.ssp")
    with zipfile.ZipFile(ssp) as z:
        members = sorted(n for n in z.namelist() if n.endswith(".fmu"))
    assert len(members) == 2 and "resources/plant.fmu" in members
    again = load_scenario(ssp, fmu_dir)
    models = {c.name: again.descriptions[c.name].modelName for c in again.components}
    assert models == {"controller_a": "DipoleUnicycleController", "robot_a": "UnicyclePlant",
                      "controller_b": "DipoleUnicycleController", "robot_b": "UnicyclePlant"}


def test_boolean_and_string_parameter_values_round_trip(fig3_ssp, tmp_path):
    from dipole_fmu.scenario.ssp_export import ssv_value
    assert [ssv_value(t, v) for t, v in [("Boolean", True), ("String", "a b"), ("Enumeration", 2), ("Real", 0.5)]] == [
        ("Boolean", "true"), ("String", "a b"), ("Integer", "2"), ("Real", "0.5")]
    ssp = rewritten(fig3_ssp, tmp_path / "types.ssp", lambda t: t.replace(
        "</ssv:Parameters>", '<ssv:Parameter name="flag"><ssv:Boolean value="true" /></ssv:Parameter>'
        '<ssv:Parameter name="label"><ssv:String value="x, y" /></ssv:Parameter></ssv:Parameters>', 1))
    params = read_ssp(ssp)["components"]["controller"]["parameters"]
    assert params["flag"] is True and params["label"] == "x, y"


def test_start_values_take_the_variable_type():
    from types import SimpleNamespace
    from dipole_fmu.scenario.values import typed
    boolean, string, enum = (SimpleNamespace(type=t, name="v") for t in ("Boolean", "String", "Enumeration"))
    assert typed("w", boolean, True) is True and typed("w", boolean, "false", from_text=True) is False
    assert typed("w", string, "text") == "text" and typed("w", enum, 3.0) == 3
    for var, value, message in [(boolean, 0.5, "is a Boolean"), (string, 1.0, "is a String"),
                                (enum, 1.5, "is an Enumeration"), (boolean, "yes", "is a Boolean")]:
        with pytest.raises(ScenarioError, match=message):
            typed("w", var, value, from_text=True)


def test_an_unknown_xml_encoding_is_a_one_line_error(fig3_ssp, fmu_dir, tmp_path):
    ssp = rewritten(fig3_ssp, tmp_path / "enc.ssp", lambda t: t.replace("encoding='UTF-8'", "encoding='bogus'", 1))
    with pytest.raises(ScenarioError, match="SystemStructure.ssd: invalid XML"):
        load_scenario(ssp, fmu_dir)


def test_file_uri_sources_are_outside_the_archive(fig3_ssp, fmu_dir, tmp_path):
    uri = (fmu_dir / "UnicyclePlant.fmu").as_uri()
    ssp = rewritten(fig3_ssp, tmp_path / "uri.ssp", lambda t: t.replace('source="resources/UnicyclePlant.fmu"',
                                                                         f'source="{uri}"'))
    with pytest.raises(ScenarioError, match="outside the archive"):
        load_scenario(ssp, fmu_dir)
    assert load_scenario(ssp, fmu_dir, allow_external_fmus=True).component("plant").fmu == fmu_dir / "UnicyclePlant.fmu"


def test_the_output_interval_format_and_the_native_backend_travel_in_the_archive(fmu_dir, tmp_path):
    import dataclasses
    scenario = load_scenario(find_scenario("fig7_brockett"), fmu_dir, backend="native")
    scenario = dataclasses.replace(scenario, record_every=50, output_format="parquet")
    ssp = export_ssp(scenario, tmp_path / "system.ssp")
    back = load_scenario(ssp, fmu_dir)
    assert back.record_every == 50 and back.step == scenario.step and back.output_format == "parquet"
    with zipfile.ZipFile(ssp) as z:  # the native FMUs themselves are in it
        fmus = [n for n in z.namelist() if n.endswith(".fmu")]
        assert fmus and all(b"(native C)" in zipfile.ZipFile(z.open(n)).read("modelDescription.xml") for n in fmus)


def test_a_run_annotation_naming_no_component_of_the_system_is_refused(fig3_ssp, fmu_dir, tmp_path):
    ssp = rewritten(fig3_ssp, tmp_path / "ghost.ssp",
                    lambda t: t.replace('<dfmu:Component name="plant"', '<dfmu:Component name="ghost"', 1))
    r = _cli("run", str(ssp), "--fmu-dir", str(fmu_dir), cwd=tmp_path)
    assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
    assert "dfmu:Component 'ghost': the system has no component of that name (it has: " in r.stderr


def test_a_sweep_takes_an_ssp_the_project_exported(fig3_ssp, fmu_dir, tmp_path):
    r = _cli("sweep", str(fig3_ssp), "--grid", "plant.x0=-1:1:2", "--stop-time", "1", "--backend", "native",
             "--workers", "1", "--out", str(tmp_path / "s"), "--fmu-dir", str(fmu_dir), cwd=tmp_path)
    assert r.returncode == 0 and "2 of 2 points" in r.stdout, r.stderr


def _start_value(name, value):
    """An SSD edit: the first start value of ``name`` in a ParameterSet set to ``value``."""
    def edit(text):
        head, rest = text.split(f'<ssv:Parameter name="{name}">', 1)
        old = re.search(r'value="[^"]*"', rest).group(0)
        return f'{head}<ssv:Parameter name="{name}">' + rest.replace(old, f'value="{value}"', 1)
    return edit


@pytest.mark.parametrize("name,value,connection", [("x", "100", "plant.x -> controller.x"),
                                                   ("u2", "50", "controller.u2 -> plant.u2")])
@pytest.mark.parametrize("command", [("run",), ("run", "--master", "continuous"),
                                     ("sweep", "--grid", "plant.x0=-1:1:2", "--workers", "1")])
def test_a_start_value_of_a_connected_input_other_than_the_consistent_one_is_refused(fig3_ssp, fmu_dir, tmp_path,
                                                                                   name, value, connection, command):
    # (run, --master continuous and sweep dropped it without a word; the TOML path refuses it)
    ssp = rewritten(fig3_ssp, tmp_path / "tampered.ssp", _start_value(name, value))
    r = _cli(*command[:1], str(ssp), *command[1:], "--fmu-dir", str(fmu_dir), "--out", str(tmp_path / "o"),
             cwd=tmp_path)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "Traceback" not in r.stderr, r.stderr
    assert (f"{ssp}: {SSD}: parameter {connection.split(' -> ')[1]} = {float(value)!r} is a start value of an input "
            f"driven by the connection {connection}, which starts it at ") in r.stderr, r.stderr
    assert not (tmp_path / "o").exists()


def test_the_consistent_start_values_of_an_exported_ssp_are_taken(fig3_ssp, fmu_dir):
    text = zipfile.ZipFile(fig3_ssp).read(SSD).decode()
    assert '<ssv:Parameter name="x">' in text and '<ssv:Parameter name="u2">' in text  # (written for OMSimulator)
    scenario = load_scenario(fig3_ssp, fmu_dir)
    assert "x" not in scenario.component("controller").start_values  # (the connection gives them)


def test_a_parameter_given_twice_is_refused(fig3_ssp, fmu_dir, tmp_path):
    # (the last value was taken without a word)
    ssp = rewritten(fig3_ssp, tmp_path / "twice.ssp", lambda t: t.replace(
        "</ssv:Parameters>", '<ssv:Parameter name="k"><ssv:Real value="7.0" /></ssv:Parameter></ssv:Parameters>', 1))
    r = _cli("run", str(ssp), "--fmu-dir", str(fmu_dir), cwd=tmp_path)
    assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
    assert f"{ssp}: {SSD}: parameter controller.k is given twice" in r.stderr, r.stderr


def test_an_export_onto_a_full_disk_names_the_file_and_leaves_nothing(fmu_dir, tmp_path, monkeypatch):
    # (it said "error: No space left on device", naming no file)
    import errno
    import os

    def full(self, *args, **kwargs):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
    monkeypatch.setattr(zipfile.ZipFile, "write", full)
    target = tmp_path / "out" / "fig3.ssp"
    r = _cli("export-ssp", "fig3_unicycle", "--fmu-dir", str(fmu_dir), "-o", str(target), cwd=tmp_path)
    assert r.returncode == 2 and r.stderr == f"dipole-fmu: error: {target}: No space left on device\n", r.stderr
    assert list(target.parent.iterdir()) == []  # (no half archive, no temporary file)
