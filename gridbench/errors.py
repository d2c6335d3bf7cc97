"""The one error type users see: a clear one-line message, exit code 2, no traceback."""


class GridbenchError(Exception):
    """A problem with something the user handed us (a suite, a map, a name, an argument).

    The message is one line and names the file, field or value at fault.
    """
