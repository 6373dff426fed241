"""The errors of dipole-fmu, in one place; each class carries the exit status the command line gives it.

Every failure a user can cause is a :class:`DipoleError`: the command line prints
:meth:`DipoleError.cli_message` as one line and exits with :attr:`DipoleError.exit_code`:

==========  =====================================================================================
exit code   what failed
==========  =====================================================================================
1           an FMU call during a run (:class:`FmiCallError`), a build (:class:`BuildError`),
            an external tool (:class:`OMSimulatorError`)
2           the user's input: options, scenario, system, FMU file, output folder, SSP, sweep,
            cross-check tree (:class:`InputError` and its subclasses)
4           writing the results (:class:`ResultWriteError`)
130         an interrupt (Ctrl-C, SIGTERM): not an error class, see :mod:`dipole_fmu.signals`
==========  =====================================================================================

Besides those, :class:`NotCompilable` (no failure: the Python loop runs instead) and
:class:`CosimAssertionError` (an ``AssertionError`` of the testing API). The model's own parameter
error (:class:`dipole_fmu.core.problems.ParameterError`) stays in the core package: the Python FMUs
carry ``core/`` and ``fmu/`` and nothing else of the package.
"""
from __future__ import annotations


class DipoleError(Exception):
    """Base class: a failure reported on one line, with its exit status."""

    #: the command line's exit status for this error
    exit_code = 1
    #: how the command line introduces the message
    label = "error"

    def cli_message(self):
        """The command line's line for this error (without the program name)."""
        return f"{self.label}: {self}"


class InputError(DipoleError, ValueError):
    """A problem with what the user gave: one line naming the file, the option or the value."""

    exit_code = 2


class UsageError(InputError):
    """A command-line option that cannot be used as given."""


class ScenarioError(InputError):
    """A scenario problem, as one line: ``file: key: what is wrong``."""


class SystemDefinitionError(InputError):
    """The system is inconsistent (unknown variable, unit or causality mismatch, algebraic loop)."""


class FmuLoadError(InputError):
    """An FMU cannot be used here; one line naming the file and what is missing."""


class SspError(InputError):
    """An SSP file cannot be read; one line naming the file and the element."""


class OutputBusyError(InputError):
    """Another run is writing into the same output folder."""


class SweepError(InputError):
    """A sweep that cannot be run as asked: one line naming the option or the value."""


class CrossCheckError(InputError):
    """A cross-check tree that cannot be written, or a model folder that cannot be checked: one line
    naming the file."""


class ResultWriteError(DipoleError):
    """A result file could not be written (disk full, no permission); one line naming the file and
    the time reached."""

    exit_code = 4
    label = "error writing results"


class BuildError(DipoleError):
    """An FMU could not be built or did not validate."""

    label = "build error"

    def cli_message(self):  # a compiler's or a validator's output, on one line
        return f"{self.label}: {' '.join(str(self).split())}"


class ModelDescriptionError(BuildError):
    """pythonfmu's XML does not match the model's declaration."""


class OMSimulatorError(DipoleError):
    """OMSimulator failed or warned; the message holds what it printed."""


class NotCompilable(Exception):
    """The system has a value type the compiled loop does not exchange (not a failure: the Python
    loop runs it, unless the compiled one was asked for)."""


class CosimAssertionError(AssertionError):
    """A co-simulation result is not what the test asked for (:mod:`dipole_fmu.testing`); the message
    says why. An AssertionError, as pytest reports one."""


def _fmi_call_error():
    """:class:`FmiCallError`, made on first use: it is fmpy's ``FMICallException`` too, and fmpy is
    imported only by what makes FMI calls (the command line starts without it)."""
    from fmpy.fmi1 import FMICallException

    class FmiCallError(DipoleError, FMICallException):
        """An FMI call returned a status other than OK (or was refused before it was made): the message
        says which instance, when (the time, where known), which call and what the FMU said.

        It is fmpy's :class:`~fmpy.fmi1.FMICallException` too (``function``, ``status``: the integer
        status, or None for a call the master refused), so code written against fmpy catches it.
        """

        label = "run failed"

        def __init__(self, component, call, status, fmu_message="", time=None, status_name=None):
            self.component, self.time, self.call, self.function = component, time, call, call
            self.status = status
            self.fmu_message = fmu_message
            one_line = " ".join(fmu_message.split())  # pythonfmu's messages span lines
            detail = f": {one_line}" if one_line else ""
            outcome = "was not called" if status_name is None and status is None else f"returned {status_name or status}"
            when = "" if time is None else f" at t={time:.9g}"
            Exception.__init__(self, f"{component}{when}: {call} {outcome}{detail}")

        def cli_message(self):
            return f"{self.label}: {self} (results up to the failure are on disk)"

    FmiCallError.__module__, FmiCallError.__qualname__ = __name__, "FmiCallError"
    return FmiCallError


def __getattr__(name):
    if name == "FmiCallError":
        globals()[name] = _fmi_call_error()
        return globals()[name]
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
