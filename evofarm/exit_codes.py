"""Provides the exit statuses of every evofarm command."""

from enum import IntEnum


class ExitStatus(IntEnum):
    SUCCESS = 0
    ERROR = 1  # something failed at run time (a network, a file system)
    USAGE = 2  # a bad experiment file, option or argument
    CTRL_C = 130
