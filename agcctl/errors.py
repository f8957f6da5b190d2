"""Exception types that the CLI turns into one-line messages and exit code 2."""


class AgcctlError(Exception):
    """Base class of every user-facing error: bad input, bad config, bad data."""


class ConfigError(AgcctlError):
    """A configuration file or value is invalid; the message names the file and key."""


class DataError(AgcctlError):
    """A data file is unreadable or fails validation; the message names file, row and problem."""


class TrainingError(AgcctlError):
    """Training cannot run on the given data or settings (e.g. data shorter than a window)."""
