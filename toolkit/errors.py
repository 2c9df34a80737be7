"""The toolkit's exceptions.

Every error caused by what a user gave us (a file, a recipe, a genotype, a parameter) is an
:class:`InputError`: its message is one line that names the thing and says what was expected.
The command line prints that line and exits with status 2. When the input was fine but the
result would not be a sound output (a grown mesh that intersects itself, say), the error is
an :class:`UnsoundOutputError`, and when it falls short of what was asked (a feature target
no selection reached), a :class:`ShortfallError`: either way nothing is written, and the
command line exits with status 1.
"""


class ToolkitError(Exception):
    """Base class of all errors raised on purpose by the toolkit."""


class InputError(ToolkitError, ValueError):
    """Bad input: a malformed file, an unknown key, a value out of range, a missing file."""


class UnsoundOutputError(ToolkitError):
    """An output would be unsound (e.g. a self-intersecting mesh), so nothing was written."""


class ShortfallError(ToolkitError):
    """The result would fall short of what was asked (a target not reached): nothing was
    written, and the message says what was reached."""
