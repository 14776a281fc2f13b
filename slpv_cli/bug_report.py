"""The full traceback of an unexpected exception (a bug), written where the user can send it."""

from __future__ import annotations

import os
import platform
import sys
import tempfile
import traceback

from slpv_cli import __version__


def write_traceback(err: BaseException) -> str:
    """Write the traceback, the command line and versions to a new file; return its path."""
    text = (
        f"slpv {__version__}, Python {platform.python_version()}, {platform.platform()}\n"
        f"command: {' '.join(sys.argv)}\n\n" + "".join(traceback.format_exception(err))
    )
    try:
        fd, path = tempfile.mkstemp(prefix="slpv-bug-", suffix=".txt")
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
    except OSError:
        return "(the traceback could not be written: the temporary folder is not writable)"
    return path
