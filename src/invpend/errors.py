"""The error every user-facing failure derives from.

The command line prints an :class:`InvpendError` as one line and exits 2;
anything else is a bug and keeps its traceback.
"""


class InvpendError(Exception):
    """Bad input (a file, a field, an argument) described in one line."""
