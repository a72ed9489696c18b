"""The error every user-facing failure derives from.

The command line prints an :class:`InvpendError` as one line and exits 2;
anything else is a bug and keeps its traceback.
"""


class InvpendError(Exception):
    """Bad input (a file, a field, an argument) described in one line."""


class DesignError(InvpendError):
    """A design that cannot be made as asked (:mod:`invpend.design` raises it)."""


class Interrupted(Exception):
    """The user stopped a command (Ctrl-C); the message says where and what was kept.

    The command line prints it as one line and exits 130, the shell's code for SIGINT.
    """


class MujocoWarning(UserWarning):
    """A warning MuJoCo raised (e.g. an unstable simulation), passed on as a Python warning."""
