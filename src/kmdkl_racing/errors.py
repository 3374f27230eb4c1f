"""The base class of errors caused by bad input (a file, a flag, a parameter).

The CLI prints these as one clear line instead of a traceback; nodes log them and fall back.
"""


class InputError(ValueError):
    """Bad input, with a message that names what is wrong and where."""
