"""The ``manicast`` command line: a thin layer that parses arguments and calls the library.

Each command group lives in its own module with a ``register(groups)`` function that adds its
sub-commands to the group parsers; ``main`` only wires them together.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys
import traceback
from collections.abc import Sequence
from pathlib import Path
from typing import NoReturn

from manicast import __version__

#: Top-level command groups and their help lines.
GROUPS: dict[str, str] = {
    "data": "inspect, generate and compare motion data",
    "train": "train a forecaster with one of the paper's recipes",
    "eval": "evaluate forecasters (Table 1) and planners (Table 2)",
    "bench": "benchmarks of the hot paths",
    "import": "import checkpoints made elsewhere (the paper's release)",
}

#: Modules under ``manicast.cli`` that register commands (one concern each).
COMMAND_MODULES: tuple[str, ...] = (
    "data_io",
    "data_synth",
    "data_convert",
    "train",
    "eval_forecast",
    "bench_forecast",
    "bench_mpc",
    "eval_plan",
    "reproduce",
    "import_release",
    "stream",
    "calibrate",
    "run",
    "bench_runtime",
)


class _Parser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line (``manicast <command>: error: ...``)."""

    def error(self, message: str) -> NoReturn:  # noqa: D102 (argparse's contract)
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def check_device(value: str) -> str:
    """An argparse ``type=`` for ``--device``: ``auto``, ``cpu``, ``cuda`` or ``cuda:N`` that exists here.

    Returns the name in :class:`~manicast.device.DeviceSpec`'s spelling (lower case, no spaces).

    Raises:
        argparse.ArgumentTypeError: an unknown device name, or a CUDA device this machine lacks.
    """
    from manicast.device import DeviceError, DeviceSpec

    try:
        return str(DeviceSpec.parse(value, None).check_available(None))
    except DeviceError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser with every registered command."""
    parser = _Parser(
        prog="manicast",
        description="ManiCast: cost-aware human forecasting and MPC for human-robot collaboration.",
    )
    parser.add_argument("--version", action="version", version=f"manicast {__version__}")
    parser.add_argument(
        "-v", "--verbose", action="store_true", help="log at DEBUG level and show tracebacks of errors"
    )
    top = parser.add_subparsers(dest="group", metavar="COMMAND")
    top.required = True
    groups: dict[str, argparse._SubParsersAction] = {"": top}
    for name, help_line in GROUPS.items():
        group_parser = top.add_parser(name, help=help_line, description=help_line)
        sub = group_parser.add_subparsers(dest="command", metavar="SUBCOMMAND")
        sub.required = True
        groups[name] = sub
    for module_name in COMMAND_MODULES:
        module = importlib.import_module(f"manicast.cli.{module_name}")
        module.register(groups)
    return parser


def _verbose_requested(argv: Sequence[str]) -> bool:
    return any(a in ("-v", "--verbose") for a in argv)


def _command_name(args: argparse.Namespace | None) -> str:
    if args is None:
        return "manicast"
    parts = [getattr(args, "group", None), getattr(args, "command", None)]
    return " ".join(["manicast", *[p for p in parts if p]])


def error_line(err: BaseException) -> str:
    """One line for an exception: its message with newlines folded, never cut.

    An exception without a message is named by its type; an ``OSError`` names the file and the
    system's reason (``'runs/x': Permission denied``).
    """
    if isinstance(err, OSError) and err.strerror:
        where = " -> ".join(repr(str(f)) for f in (err.filename, err.filename2) if f is not None)
        text = f"{where}: {err.strerror}" if where else err.strerror
    elif isinstance(err, KeyError) and len(err.args) == 1:
        text = f"missing key {err.args[0]!r}"
    else:
        text = str(err)
    text = " ".join(text.split())
    kind = type(err).__name__
    if not text:
        return kind
    if isinstance(err, (ValueError, OSError, KeyError)) and not isinstance(err, UnicodeError):
        return text
    return f"{kind}: {text}"


def _inputs(args: argparse.Namespace | None) -> list[str]:
    """The paths a command was given (``--data``, ``--checkpoints``, positional files, ...)."""
    if args is None:
        return []
    found = []
    for name, value in sorted(vars(args).items()):
        values = value if isinstance(value, (list, tuple)) else [value]
        for v in values:
            if isinstance(v, Path):
                found.append(
                    f"{'--' + name.replace('_', '-') if name not in ('path', 'a', 'b') else name}={v}"
                )
    return found


def _with_inputs(line: str, args: argparse.Namespace | None, err: BaseException | None = None) -> str:
    """``line``, plus the command's input paths when the message names no file at all."""
    if args is None or getattr(err, "path", None) or getattr(err, "filename", None):
        return line
    paths = [
        str(v)
        for name, value in vars(args).items()
        for v in (value if isinstance(value, (list, tuple)) else [value])
        if isinstance(v, Path)
    ]
    if not paths or any(p in line for p in paths):
        return line
    return f"{line} (inputs: {', '.join(_inputs(args))})"


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``manicast`` console script; returns the process exit code.

    The one error boundary of the command line: a bad argument exits with 2, every exception a
    command raises becomes one line ``manicast: error: <message>`` on stderr (the message
    names the input and the problem) and exit code 1 (130 on Ctrl-C); ``-v`` adds the traceback.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    verbose = _verbose_requested(argv)
    if verbose:  # -v is accepted anywhere on the line, not only before the command
        argv = ["-v", *[a for a in argv if a not in ("-v", "--verbose")]]
    args = None
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        logging.basicConfig(
            level=logging.DEBUG if args.verbose else logging.INFO,
            format="%(levelname)s %(name)s: %(message)s",
        )
        handler = getattr(args, "handler", None)
        if handler is None:
            parser.print_help()
            return 2
        return int(handler(args) or 0)
    except SystemExit as exit_:  # argparse (usage errors, --help, --version)
        code = exit_.code
        return code if isinstance(code, int) else (0 if code is None else 2)
    except KeyboardInterrupt:
        print(f"{_command_name(args)}: interrupted", file=sys.stderr)
        return 130
    except RecursionError:
        if verbose:
            traceback.print_exc()
        print(
            f"manicast: error: {_with_inputs('the input is nested too deeply to process', args)}",
            file=sys.stderr,
        )
        return 1
    except Exception as err:  # noqa: BLE001 (the one boundary: every failure becomes one line)
        if verbose:
            traceback.print_exc()
        print(f"manicast: error: {_with_inputs(error_line(err), args, err)}", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
