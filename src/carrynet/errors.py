"""User-facing error types: the command line turns these into one-line messages."""


class CarrynetError(Exception):
    """Base of the errors that are the user's to fix, not bugs."""


class ConfigError(CarrynetError, ValueError):
    """A configuration mistake: unknown key, wrong type, value out of range."""


class SimulationError(CarrynetError, RuntimeError):
    """A run that cannot go on (for example a diverging plant); the message says why."""
