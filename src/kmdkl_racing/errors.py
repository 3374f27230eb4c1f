"""The base class of errors caused by bad input (a file, a flag, a parameter).

The CLI prints these as one clear line instead of a traceback; nodes log them and fall back.
"""


class InputError(ValueError):
    """Bad input, with a message that names what is wrong and where."""


class TruthLeak(BaseException):
    """A car's software read the simulated world's true state (`sim.world.World.sealed`).

    A BaseException on purpose: the guards that keep a car running whatever goes wrong (the
    predictor's CAV fallback, the MPCC's fallback) catch Exception, and must not absorb this.
    """
