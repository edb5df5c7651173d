"""The project's one user-error type: bad input from whoever calls it, said in one line.

``ship-gym``'s ``main`` turns a :class:`UserInputError` into ``ship-gym: error: <message>`` and
exit status 2; any other exception is a bug and stays a traceback. The module imports nothing of
the project, so every layer may raise it.
"""


class UserInputError(ValueError):
    """Bad input from a user: an argument, a file, a config, an id, an entrant spec, a checkpoint.

    A subclass of :class:`ValueError`, so that every caller and test catching ``ValueError`` for a
    bad argument keeps working; the project's other user-facing errors subclass it in turn.
    """
