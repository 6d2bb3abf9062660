"""User-facing errors: the CLI turns these into one line on stderr and exit code 2."""


class DoorlogError(Exception):
    """An error caused by the input (file, config, arguments), not by a bug."""


class LogFormatError(DoorlogError):
    """The file is not a log doorlog can read."""


class MissingTopicError(DoorlogError):
    """A requested topic is not in the log."""


class DecodeError(DoorlogError):
    """A message could not be decoded (unknown encoding, corrupt bytes)."""


class ConfigError(DoorlogError):
    """A configuration file or value is invalid."""


class TFLookupError(DoorlogError):
    """A transform could not be looked up (unknown frame, disconnected tree, time out of range)."""
