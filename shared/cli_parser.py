"""The argument parser of every command: a usage error is one line, not the usage block."""

from __future__ import annotations

import argparse


class CliParser(argparse.ArgumentParser):
    """``argparse.ArgumentParser`` whose errors read ``PROG: error: MESSAGE (see PROG --help)``, exit 2.

    Sub-commands made with ``add_subparsers`` are CliParsers too.
    """

    def error(self, message: str):  # argparse's own prints the whole usage before the one useful line
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")
