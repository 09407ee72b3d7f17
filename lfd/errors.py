"""The one exception type the CLI turns into a one-line message and a non-zero exit."""


class LfdError(Exception):
    """A user-facing error: bad input, a missing file, a run that cannot continue.

    Raise it with a message that names the bad value and, where there is a fixed set of valid
    values, lists them. The CLI prints ``error: <message>`` and exits with status 2; nothing
    catches it silently.
    """


def one_of(kind: str, value: str, valid) -> LfdError:
    """An error for a value outside a known set, listing the set."""
    return LfdError(f"unknown {kind} '{value}'; valid: {', '.join(sorted(valid))}")
