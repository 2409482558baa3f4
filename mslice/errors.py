"""The one exception type that stages raise for bad input."""


class MsliceError(Exception):
    """Bad input or an impossible request, worded for the person who gave it.

    The message is one line. The CLI prefixes it with the file it concerns and
    exits with status 1; it never shows a traceback for this error.
    """
