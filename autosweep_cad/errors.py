"""The project's exceptions and the exit codes the CLI maps them to.

Every error a user can cause is an :class:`AutosweepError` whose ``str`` is the one
line the CLI prints after ``error:``. Kernel failures are chained with ``raise ... from``
so ``--debug`` still shows the OpenCascade cause.
"""

from __future__ import annotations

import re
from enum import IntEnum

_CONTROL = re.compile(r"[\x00-\x1f\x7f]")


class ExitCode(IntEnum):
    """Exit statuses shared by every ``autosweep`` command (documented in the README)."""

    OK = 0
    INTERNAL = 1  #: a failure inside the CAD kernel or another bug
    BAD_INPUT = 2  #: the input was wrong; the message says where
    NOTHING_FOUND = 3  #: valid input, but no part was found in it


class AutosweepError(Exception):
    """Base class: ``str(err)`` is a complete one-line message."""

    exit_code: ExitCode = ExitCode.INTERNAL

    def __init__(self, where: str, what: str) -> None:
        self.where = where
        self.what = what
        text = f"{where}: {what}" if where else what
        # One line, whatever a file name or a field holds: control characters are escaped.
        super().__init__(_CONTROL.sub(lambda m: repr(m.group())[1:-1], text))

    def __reduce__(self):
        # Pickled as its two fields (the default would re-call __init__ with the joined
        # message alone): errors cross from a worker process to the CLI intact.
        return (type(self), (self.where, self.what))


class BadInputError(AutosweepError):
    """A file, option or value given by the user is unusable."""

    exit_code = ExitCode.BAD_INPUT


class PartGraphError(BadInputError):
    """A part graph violates the schema or its geometric rules.

    ``where`` is a dotted location such as ``body_0.profile.radius`` or ``camera.fx``.
    """


class NothingFoundError(AutosweepError):
    """Valid input in which no part could be found or modeled."""

    exit_code = ExitCode.NOTHING_FOUND


class SweepError(AutosweepError):
    """OpenCascade failed to build a part that passed validation (a kernel problem)."""

    exit_code = ExitCode.INTERNAL


class ExportError(AutosweepError):
    """Writing an output file failed."""

    exit_code = ExitCode.INTERNAL


class WeightsError(AutosweepError):
    """A network's weights file is missing, corrupt or made for another network.

    User-given weights (``--weights``) are bad input; the shipped ones failing is an
    install problem, and says so.
    """

    exit_code = ExitCode.BAD_INPUT
