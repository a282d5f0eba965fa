"""``gcs``: the command-line tool, a thin layer over the Python API.

Each sub-command lives in its own module ``<name>_cmd`` with a ``register(subparsers)``
function that adds its parser and sets ``func``.  Only the module of the command that runs is
imported: ``gcs --help`` lists every command from :data:`COMMANDS`, a static table of names and
help lines (``tests/core/test_cli_imports.py`` checks it against the modules), so that a command
starts without importing what the others need.  Exit codes: 0 success, 2 invalid input (one-line
message, no traceback), 3 a requirement not met with ``--strict``, 1 internal error.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

from ..errors import GCSError

__all__ = ["main", "build_parser", "COMMANDS", "COMMAND_MODULES", "EXIT_INPUT", "EXIT_REQUIREMENT"]

EXIT_INPUT = 2
EXIT_REQUIREMENT = 3

#: Sub-command name → its help line in ``gcs --help`` (the ``help=`` of the module's parser), in
#: the order of ``gcs --help``.
COMMANDS = {
    "design": "database, LQ design and gain table (GCS steps 1-2)",
    "analyze": "stability of the detailed loop at every instant (GCS step 3)",
    "simulate": "time-domain simulation of every scenario and performance indexes (GCS step 4)",
    "run": "design + analyze + simulate in one go (GCS steps 1-4)",
    "tune": "search Q/R, the design instant and the tunable filter parameters until every requirement is met",
    "report": "design report: self-contained HTML (interactive plots) and PDF",
    "export": "gain tables, coefficients, state-space models and filter chain as CSV, JSON, .mat or a C header",
    "montecarlo": "statistical (Monte Carlo) simulation of the design with dispersions",
    "warmup": "compile and cache the numba kernels (once after installing; servers do it at start)",
}

#: The sub-command module names (``gcs_core.cli.<name>_cmd``).
COMMAND_MODULES = tuple(COMMANDS)


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # usage errors: one line, exit 2
        self.print_usage(sys.stderr)
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        raise SystemExit(EXIT_INPUT)


def _command_of(argv) -> str | None:
    """The sub-command named on the command line: the first argument that is not an option (the
    top-level options take no value)."""
    return next((a for a in argv if not a.startswith("-")), None)


def build_parser(command: str | None = "*") -> argparse.ArgumentParser:
    """The ``gcs`` parser.  ``command`` names the one sub-command whose module is imported and
    whose full parser is registered; every other command gets a bare parser with its help line.
    ``"*"`` (the default) registers them all."""
    from .. import __version__

    parser = _Parser(
        prog="gcs",
        description="GCS Studio: gain computation strategy for launcher attitude control "
        "(database, LQ design and gain tables, stability, performance, reports).",
        epilog="Exit codes: 0 ok, 2 invalid input, 3 a requirement is not met (--strict), "
        "1 internal error.  Set GCS_DEBUG=1 to see tracebacks.",
    )
    parser.add_argument("--version", action="version", version=f"gcs {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name, help_line in COMMANDS.items():
        if command in ("*", name):
            importlib.import_module(f".{name}_cmd", __name__).register(sub)
        else:
            sub.add_parser(name, help=help_line)
    return parser


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(_command_of(argv))
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return EXIT_INPUT
    try:
        code = args.func(args)
        return int(code or 0)
    except GCSError as exc:
        if os.environ.get("GCS_DEBUG"):
            raise
        print(f"gcs: error: {exc}", file=sys.stderr)
        return EXIT_INPUT
    except OSError as exc:
        if os.environ.get("GCS_DEBUG"):
            raise
        name = exc.filename if exc.filename is not None else ""
        print(f"gcs: error: {name}: {exc.strerror or exc}", file=sys.stderr)
        return EXIT_INPUT
    except KeyboardInterrupt:
        print("gcs: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # pragma: no cover - a bug: one line, not a traceback
        if os.environ.get("GCS_DEBUG"):
            raise
        print(f"gcs: internal error: {type(exc).__name__}: {exc} (set GCS_DEBUG=1 for a traceback)",
              file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
