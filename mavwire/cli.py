"""The parser every program of the project starts its command line from.

The companion, the emulator and the two flight commands (``tools.fly``, ``tools.sim``) document
their exit statuses (:class:`mavwire.exit_codes.ExitCode`) and ports in a hand-laid table after
the options; :func:`program_parser` keeps that layout as written, the same way in each program.
"""

from __future__ import annotations

import argparse

__all__ = ["program_parser"]


def program_parser(prog: str, description: str, epilog: str) -> argparse.ArgumentParser:
    """An argument parser whose ``--help`` shows ``description`` and ``epilog`` line for line."""
    return argparse.ArgumentParser(
        prog=prog,
        description=description,
        epilog=epilog,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
