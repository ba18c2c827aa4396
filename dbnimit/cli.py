"""The ``dbnimit`` command line: one sub-command per module in :mod:`dbnimit.commands`.

A command module defines ``NAME``, ``HELP``, ``add_arguments(parser)`` and ``run(args) -> int``;
adding a command is adding such a module (no edits here).

:func:`main` is the one error boundary of every command (docs/errors.md): a user error is one
line ``dbnimit CMD: error: FILE: key: expected …, got …`` and exit code 2; a task that ran and
failed is exit code 1 (the command's own return value); a bug is one line pointing to a log file
that holds the traceback, exit code 3; Ctrl-C is exit code 130 and SIGTERM 143, one line each,
with no half-written file left (see :mod:`dbnimit.fileio`).
"""

from __future__ import annotations

import argparse
import datetime
import errno
import importlib
import os
import pkgutil
import signal
import sys
import tempfile
import traceback
from pathlib import Path

from . import __version__, commands
from .errors import DbnimitError

EXIT_OK = 0
EXIT_FAILED = 1       # the command ran and the task did not succeed (e.g. simulate, demo)
EXIT_USER_ERROR = 2   # bad input, bad option, wrong path: nothing was computed or written
EXIT_BUG = 3          # an unexpected exception (a bug in dbnimit); traceback in the log file
EXIT_INTERRUPTED = 130
EXIT_TERMINATED = 143
EXIT_BROKEN_PIPE = 141

_USER_OS_ERRORS = (errno.ENOENT, errno.EACCES, errno.EPERM, errno.EISDIR, errno.ENOTDIR, errno.ENOSPC,
                   errno.EROFS, errno.EEXIST, errno.EDQUOT, errno.ENAMETOOLONG, errno.ELOOP, errno.EXDEV)


class Terminated(BaseException):
    """Raised in the main thread on SIGTERM so every ``finally`` (temporary files) runs."""


class _Parser(argparse.ArgumentParser):
    """argparse with one-line usage errors (exit code 2) that point to ``--help``."""

    def error(self, message: str) -> None:
        """Print one line ``PROG: error: MESSAGE (see PROG --help)`` and exit with code 2."""
        self.exit(EXIT_USER_ERROR, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _command_modules():
    """The command modules of :mod:`dbnimit.commands`, sorted by name (private ones skipped)."""
    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda m: m.name):
        if not info.name.startswith("_"):
            yield importlib.import_module(f"{commands.__name__}.{info.name}")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every registered sub-command."""
    parser = _Parser(
        prog="dbnimit", description="Robot imitation learning as inference in a dynamic Bayesian network.",
        epilog="Exit codes: 0 success, 1 the task ran and failed, 2 bad input (one line naming the file and key), "
               "3 internal error (traceback in a log file), 130 interrupted. See docs/errors.md.",
    )
    parser.add_argument("--version", action="version", version=f"dbnimit {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for module in _command_modules():
        p = sub.add_parser(module.NAME, help=module.HELP, description=module.HELP)
        module.add_arguments(p)
        p.set_defaults(_run=module.run)
    return parser


def log_dir() -> Path:
    """Where crash logs go: $DBNIMIT_LOG_DIR, else $XDG_STATE_HOME/dbnimit (~/.local/state/dbnimit)."""
    if os.environ.get("DBNIMIT_LOG_DIR"):
        return Path(os.environ["DBNIMIT_LOG_DIR"])
    state = os.environ.get("XDG_STATE_HOME") or str(Path.home() / ".local" / "state")
    return Path(state) / "dbnimit"


def write_crash_log(command: str, argv: list[str], exc: BaseException) -> Path | None:
    """Write the traceback of ``exc`` to a new log file; its path, or None when nowhere is writable."""
    from .fileio import atomic_write_bytes

    stamp = datetime.datetime.now(datetime.timezone.utc).strftime("%Y%m%dT%H%M%SZ")
    text = (f"dbnimit {__version__} crash in '{command}'\nargv: {argv}\npython: {sys.version.split()[0]}\n\n"
            + "".join(traceback.format_exception(type(exc), exc, exc.__traceback__)))
    for folder in (log_dir(), Path(tempfile.gettempdir())):
        try:
            return atomic_write_bytes(folder / f"dbnimit-crash-{stamp}-{os.getpid()}.log", text.encode())
        except (OSError, DbnimitError):
            continue
    return None


def _one_line(text: object) -> str:
    """``text`` on one line (a newline inside a quoted value must not break the one-line rule)."""
    return " ".join(str(text).split()) or "(no message)"


def _os_error_message(exc: OSError) -> str | None:
    """A user-facing line for an operating-system error about a file, or None for anything else."""
    if exc.errno not in _USER_OS_ERRORS:
        return None
    name = exc.filename if exc.filename is not None else ""
    what = exc.strerror or str(exc)
    return f"{name}: {what.lower() if what else 'cannot access'}" if name else what


def _on_sigterm(signum: int, frame: object) -> None:
    """Turn SIGTERM / SIGHUP into an exception so the write in progress cleans up after itself."""
    raise Terminated()


def main(argv: list[str] | None = None) -> int:
    """Entry point of the console script: run one command inside the error boundary (docs/errors.md)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    command = next((a for a in argv if not a.startswith("-")), "")
    previous: dict[int, object] = {}
    for sig in (signal.SIGTERM, getattr(signal, "SIGHUP", None)):
        if sig is None:
            continue
        try:
            previous[sig] = signal.signal(sig, _on_sigterm)
        except (ValueError, OSError):   # not the main thread: leave signals alone
            pass
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        if not getattr(args, "_run", None):
            parser.print_help()
            return EXIT_USER_ERROR
        command = args.command
        return int(args._run(args) or 0)
    except DbnimitError as exc:
        print(f"dbnimit {command}: error: {_one_line(exc)}", file=sys.stderr)
        return EXIT_USER_ERROR
    except KeyboardInterrupt:
        print(f"\ndbnimit {command}: interrupted; no half-written file was left", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Terminated:
        print(f"dbnimit {command}: terminated (SIGTERM or SIGHUP); no half-written file was left", file=sys.stderr)
        return EXIT_TERMINATED
    except BrokenPipeError:              # `dbnimit ... | head`: the reader left; stop quietly
        try:
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        except OSError:
            pass
        return EXIT_BROKEN_PIPE
    except OSError as exc:
        message = _os_error_message(exc)
        if message is None:
            return _crash(command, argv, exc)
        print(f"dbnimit {command}: error: {_one_line(message)}", file=sys.stderr)
        return EXIT_USER_ERROR
    except Exception as exc:  # noqa: BLE001 - the boundary: any other exception is a bug
        return _crash(command, argv, exc)
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def _crash(command: str, argv: list[str], exc: BaseException) -> int:
    """Report an unexpected exception in one line with the path of the log holding its traceback."""
    log = write_crash_log(command, argv, exc)
    where = f"traceback in {log}" if log is not None else "no log could be written"
    print(f"dbnimit {command}: internal error: {type(exc).__name__}: {_one_line(exc)[:200]} "
          f"(a bug in dbnimit; {where}; please report it)", file=sys.stderr)
    return EXIT_BUG


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
