"""Errors a user can act on. The CLI prints them as one line, without a traceback."""


class HoloError(Exception):
    """Base class of user-facing errors (bad input files, fields, values)."""


class InputError(HoloError, ValueError):
    """An input file, field or value is missing, malformed or out of range."""
