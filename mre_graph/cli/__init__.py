"""The ``mre`` command. Each sub-command is one module of this package with ``NAME``,
``HELP``, ``configure(parser)`` and ``run(args) -> exit code``; a new command is a new
module listed in ``COMMANDS``. Only the module of the command given is imported (``mre
validate`` does not load the renderer's modules); help without a command imports them all.

Exit codes: 0 success, 1 a user error (one line per problem on stderr), 2 a bug,
in MRE or in a node's code (a plugin's): ``--debug`` shows the traceback; 130 interrupted by
Ctrl-C (SIGINT), 143 by SIGTERM.
"""
from __future__ import annotations

import argparse
import importlib
import os
import sys
import traceback
from types import ModuleType
from typing import Sequence

from ..errors import MreError, NodeBug, display_path, sanitize
from ..files import WriteError
from .options import Parser, add_common, glue_negative_values

COMMANDS = ("render", "validate", "nodes", "graph", "schema", "bench", "watch")  # modules of this package
# Commands that only read and print: the console script leaves them without freeing what they
# built (a 5000-object patch's values take 0.1 s to free, 8 % of its `mre validate`).
LEAVE_WITHOUT_TEARDOWN = ("validate",)


def _command(name: str) -> ModuleType:
    return importlib.import_module(f"{__name__}.{name}")


def _given_command(argv: Sequence[str]) -> str | None:
    """The command named in ``argv`` (its first word that is not an option), if it is one."""
    word = next((a for a in argv if not a.startswith("-")), None)
    return word if word in COMMANDS else None


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The whole ``mre`` parser, or with ``only`` the one command that will run."""
    from ..version import __version__
    parser = Parser(prog="mre", description="Render and inspect MRE node patches.")
    parser.add_argument("--version", action="version", version=f"mre {__version__}")
    parser.add_argument("--debug", action="store_true", help="show tracebacks for errors")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)
    for command in (_command(name) for name in ((only,) if only else COMMANDS)):
        p = sub.add_parser(command.NAME, help=command.HELP, description=command.HELP)
        command.configure(p)
        add_common(p, gl=getattr(command, "USES_GL", True))
        p.set_defaults(run=command.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    argv = glue_negative_values(list(sys.argv[1:] if argv is None else argv))
    debug = "--debug" in argv
    try:
        args = build_parser(_given_command(argv)).parse_args(argv)
        if args.command is None:
            build_parser().print_help()
            return 1
        return args.run(args)
    except MreError as exc:
        if debug:
            traceback.print_exception(exc)  # with the chain: a node's own exception comes first
        for d in exc.diagnostics:
            print(f"mre: error: {d}", file=sys.stderr)
        return 2 if isinstance(exc, NodeBug) else 1
    except BrokenPipeError:  # the reader of our output went away (`mre render --stats | head -c1`)
        _silence_stdout()
        print("mre: error: output stream closed (broken pipe)", file=sys.stderr)
        return 1
    except WriteError as exc:  # writing an output failed: disk full, file size limit, permissions
        if debug:
            traceback.print_exc()
        print(f"mre: error: {sanitize(f'{display_path(exc.filename)}: cannot write: {exc.strerror or exc}')}",
              file=sys.stderr)
        return 1
    except OSError as exc:  # the environment refused: disk full, permissions, file size limit
        if debug:
            traceback.print_exc()
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"mre: error: {sanitize(where + (exc.strerror or str(exc)))}", file=sys.stderr)
        return 1
    except KeyboardInterrupt as exc:  # Ctrl-C: 130; SIGTERM (where a command turns it into one): 143
        print("mre: interrupted", file=sys.stderr)
        return getattr(exc, "exit_code", 130)  # as render.interrupt_code, without importing it
    except Exception as exc:  # a bug: still one line, the traceback on request
        if debug:
            traceback.print_exc()
        print(sanitize(f"mre: internal error: {type(exc).__name__}: {exc} (rerun with --debug for the traceback)",
                       600), file=sys.stderr)
        return 2


def entry() -> None:
    """The ``mre`` console script: :func:`main`, then the process's exit. A command of
    LEAVE_WITHOUT_TEARDOWN has written all it writes to stdout and stderr, which are flushed;
    the process then ends at once, as the operating system frees its memory faster than
    Python's object-by-object teardown."""
    code = main()
    if _given_command(sys.argv[1:]) in LEAVE_WITHOUT_TEARDOWN:
        try:
            sys.stdout.flush()
            sys.stderr.flush()
        except (OSError, ValueError):  # the reader went away: exit as main() would have
            code = code or 1
        os._exit(code)
    sys.exit(code)


def _silence_stdout() -> None:
    """Point stdout at /dev/null so that the interpreter's final flush does not fail again."""
    import os
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):
        pass
