"""The `mps` console command: a registry of subcommands found as ``scripts/cmd_*.py`` modules.

Each ``cmd_<name>.py`` is the subcommand ``<name>`` (underscores read as dashes): ``HELP`` is its line
in ``mps --help``, the second paragraph of its docstring the description of ``mps <name> --help``,
``add_arguments(parser)`` adds its arguments and ``run(args)`` runs it, returning an exit status. (A
module may instead define ``register(subparsers)`` that adds its parser and sets ``func`` itself.)
Exit 0 on success, 2 on bad input (one readable line on stderr), 1 on a failure during the run, 130 on
SIGINT or SIGTERM at any moment (models.signals; one line); ``--debug`` shows the traceback.
``args.command_line`` is the command as typed (for manifests).
"""

from __future__ import annotations

import argparse
import importlib
import os
import pkgutil
import shlex
import sys
import traceback

import scripts


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose usage errors are one line naming the (sub)command, exit status 2.

    Subcommand parsers are made of the same class (argparse's default), so ``mps plan --bogus``
    prints ``mps plan: error: unrecognized arguments: --bogus (see mps plan --help)``.
    """

    def error(self, message: str) -> None:  # type: ignore[override]
        one_line = " ".join(message.split())
        self.exit(2, f"{self.prog}: error: {one_line} (see {self.prog} --help)\n")

    def subcommand(self, name: str) -> argparse.ArgumentParser:
        """The parser of subcommand ``name`` (this parser when it has none by that name)."""
        for action in self._actions:
            if isinstance(action, argparse._SubParsersAction) and name in action.choices:
                return action.choices[name]
        return self


def build_parser() -> argparse.ArgumentParser:
    """The top-level parser with every registered subcommand."""
    parser = _Parser(
        prog="mps",
        description="Physics-backed hybrid mission planning for UAV/UGV teams on real terrain.",
    )
    parser.add_argument("--debug", action="store_true", help="show the full traceback on errors")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for info in sorted(pkgutil.iter_modules(scripts.__path__), key=lambda m: m.name):
        if info.name.startswith("cmd_"):
            module = importlib.import_module(f"scripts.{info.name}")
            if hasattr(module, "add_arguments"):
                p = sub.add_parser(
                    info.name.removeprefix("cmd_").replace("_", "-"),
                    help=module.HELP,
                    description=description_of(module),
                )
                module.add_arguments(p)
                p.set_defaults(func=module.run)
            else:
                module.register(sub)
    return parser


def description_of(module) -> str:
    """The second paragraph of ``module``'s docstring on one line (the ``--help`` description)."""
    paragraphs = (module.__doc__ or "").split("\n\n")
    return " ".join(paragraphs[1].split()) if len(paragraphs) > 1 else ""


def main(argv: list[str] | None = None) -> int:
    """Run ``mps`` with ``argv`` (default: sys.argv[1:]) and return the exit status.

    SIGINT and SIGTERM are handled from the first line (models.signals): exit 130 and one line. As
    the console command (``argv`` None) both are ignored after the command, so a signal during
    interpreter teardown changes nothing; in-process callers get their own handlers back.
    """
    os.environ.setdefault("MUJOCO_GL", "egl")  # must precede any mujoco import
    from models.signals import interrupts, settle

    words = list(sys.argv[1:] if argv is None else argv)
    with interrupts(restore=argv is not None):
        status = None
        try:
            status = _dispatch(words)
        except KeyboardInterrupt:
            pass
        finally:
            came = settle()  # also a signal whose KeyboardInterrupt a library swallowed
        if status is None or came:
            name = next((w for w in words if not w.startswith("-")), None)
            print(f"mps{' ' + name if name else ''}: interrupted", file=sys.stderr)
            return 130
        return status


def _dispatch(argv: list[str]) -> int:
    """Parse ``argv`` and run the subcommand; map the project's errors to exit statuses 2 and 1."""
    from models.errors import InputError, MpsError

    command_line = "mps " + shlex.join(argv)
    parser = build_parser()
    args, extra = parser.parse_known_args(argv)
    if extra:  # argparse would blame "mps"; the subcommand's parser names itself
        parser.subcommand(args.command).error(f"unrecognized arguments: {' '.join(extra)}")
    try:
        args.command_line = command_line
        status = args.func(args)
        return int(status or 0)
    except MpsError as exc:
        from models.signals import signals_received

        if signals_received():  # an error the signal caused (e.g. inside a C call): report the signal
            raise KeyboardInterrupt from exc
        if args.debug:
            traceback.print_exc()
        kind, status = ("error", 2) if isinstance(exc, InputError) else ("failed", 1)
        print(f"mps {args.command}: {kind}: {exc}", file=sys.stderr)
        return status
    except BrokenPipeError:  # output piped into e.g. `head`, which closed early: not an error
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


if __name__ == "__main__":
    sys.exit(main())
