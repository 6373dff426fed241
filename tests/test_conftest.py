"""The test suite's own machinery (tests/conftest.py): the third-party tools built once, before the
tests start, however many workers and test runs want them."""
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

HERE = Path(__file__).parent

#: a stand-in for third_party/fmi-tools/build.sh: says each call in the log, then "builds" the tools
#: (after a while, so that a second build at once would show) or fails
FAKE_BUILD = """\
#!/usr/bin/env bash
echo "build $1 $$" >> "$BUILD_LOG"
sleep 2
[ -n "$BUILD_FAILS" ] && { echo "no compiler for $1" >&2; exit 1; }
prefix="${XDG_CACHE_HOME}/fmi-checkers"
case "$1" in
  checkers) mkdir -p "$prefix/bin" && touch "$prefix/bin/fmuCheck.linux64" "$prefix/bin/fmusim" ;;
  omsimulator) mkdir -p "$prefix/omsimulator/bin" && touch "$prefix/omsimulator/bin/OMSimulator" ;;
esac
"""


#: the tools the project's tests run (not written as this suite's own tests ask for a tool, which
#: would have this suite's run build them)
TOOLS = ("fmusim", "OMSimulator")


def _project(tmp_path):
    """A test project with tests/conftest.py as its conftest, a fake build.sh where the conftest
    looks for it, and two test files (one a worker each) that run fmusim and OMSimulator."""
    root = tmp_path / "project"
    (root / "third_party" / "fmi-tools").mkdir(parents=True)
    (root / "third_party" / "fmi-tools" / "build.sh").write_text(FAKE_BUILD)
    (root / "tests").mkdir()
    shutil.copy(HERE / "conftest.py", root / "tests" / "conftest.py")
    for name in ("a", "b"):
        (root / "tests" / f"test_{name}.py").write_text(textwrap.dedent(f"""
            import os
            def test_{name}_runs_the_tools(fmi_tool):
                with open(os.environ["BUILD_LOG"], "a") as log:
                    log.write("test {name}\\n")
                assert fmi_tool({TOOLS[0]!r}).is_file() and fmi_tool({TOOLS[1]!r}).is_file()
            """))
    return root


def _pytest(root, tmp_path, *args, **env):
    environment = {k: v for k, v in os.environ.items() if k not in ("DIPOLE_REQUIRE_FMI_TOOLS", "PYTEST_ADDOPTS")}
    environment.update(XDG_CACHE_HOME=str(tmp_path / "cache"), BUILD_LOG=str(tmp_path / "log"),
                       PATH=os.pathsep.join(p for p in os.environ["PATH"].split(os.pathsep)
                                            if not any((Path(p) / t).exists() for t in TOOLS)),
                       **env)
    return subprocess.Popen([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-n", "2",
                             "--rootdir", str(root), *args, str(root / "tests")], cwd=root, env=environment,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


@pytest.mark.slow  # (three test runs in pytest-xdist, ~10 s)
def test_missing_tools_are_built_once_before_the_workers_start_and_said(tmp_path):
    pytest.importorskip("xdist")
    root = _project(tmp_path)
    runs = [_pytest(root, tmp_path), _pytest(root, tmp_path)]  # two test runs at once, two workers each
    outputs = [run.communicate(timeout=120)[0] for run in runs]
    assert [run.returncode for run in runs] == [0, 0], outputs
    log = (tmp_path / "log").read_text().splitlines()
    builds = [line.split()[1] for line in log if line.startswith("build")]
    assert sorted(builds) == ["checkers", "omsimulator"], log  # each once, of four workers in two runs
    assert all(line.startswith("build") for line in log[:2]), log  # before any test ran
    said = "\n".join(outputs)
    assert "building fmuCheck.linux64 and fmusim from third_party/fmi-tools into" in said  # (under -q)
    assert "building OMSimulator" in said and "about 3-5 minutes on 2 cores" in said, said
    # deselected by -m: nothing built (and nothing to build now either)
    shutil.rmtree(tmp_path / "cache")
    (tmp_path / "log").unlink()
    run = _pytest(root, tmp_path, "-m", "not external", "-n", "0")  # (also: without pytest-xdist)
    out = run.communicate(timeout=120)[0]
    assert run.returncode == 5 and not (tmp_path / "log").exists(), out  # (5: no test selected)


@pytest.mark.slow  # (a test run in pytest-xdist, ~5 s)
def test_a_tool_that_cannot_be_built_is_tried_once_and_its_tests_skip(tmp_path):
    pytest.importorskip("xdist")
    root = _project(tmp_path)
    run = _pytest(root, tmp_path, "-rs", BUILD_FAILS="1")
    out = run.communicate(timeout=120)[0]
    assert run.returncode == 0 and "2 skipped" in out, out
    log = (tmp_path / "log").read_text().splitlines()
    assert sorted(line.split()[1] for line in log if line.startswith("build")) == ["checkers", "omsimulator"], log
    assert "the build of fmuCheck.linux64 and fmusim failed (their tests skip): no compiler for checkers" in out
    assert "fmusim could not be built here: run bash third_party/fmi-tools/build.sh checkers" in out, out


def test_hypothesis_examples_have_no_deadline():
    # (its default, 200 ms an example, fails a test whose process a loaded machine did not schedule)
    from hypothesis import settings
    assert settings.default.deadline is None and settings().deadline is None
