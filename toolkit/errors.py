"""The toolkit's exceptions.

Every error caused by what a user gave us (a file, a recipe, a genotype, a parameter) is an
:class:`InputError`: its message is one line that names the thing and says what was expected.
The command line prints that line and exits with status 2.
"""


class ToolkitError(Exception):
    """Base class of all errors raised on purpose by the toolkit."""


class InputError(ToolkitError, ValueError):
    """Bad input: a malformed file, an unknown key, a value out of range, a missing file."""
