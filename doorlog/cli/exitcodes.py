"""The ``doorlog`` command's exit codes (documented in the README)."""

OK = 0
INTERNAL = 1  # an unexpected error (a bug: DOORLOG_DEBUG=1 shows the traceback)
USAGE = 2  # the command line: unknown command or option, a value of the wrong type
BAD_INPUT = 3  # unreadable or invalid input: missing or corrupt log, missing topic, bad config
FAILED = 4  # the job ran, but a stage (run) or a log (batch) failed; the rest is written
INTERRUPTED = 130  # Ctrl-C
