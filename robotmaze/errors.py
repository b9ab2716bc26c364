"""Errors the user can fix: the CLI reports them as one line with exit status 2."""


class UsageError(ValueError):
    """Bad input: a missing or broken file, an invalid option value."""


def first_line(error: BaseException) -> str:
    """The first line of an exception's message (its type name if it has none)."""
    text = str(error).strip()
    return text.splitlines()[0] if text else type(error).__name__
