"""The start-up dialog: participant, session and a study's own fields, as Builder asks them.

PsychoPy Builder opens its experiment with a dialog of ``expInfo``; :func:`ask` is the same
(PsychoPy's ``gui.DlgFromDict``), titled with the experiment's name, with the participant
and session first and the config's ``experiment.fields`` after them. It needs a display
and Qt (PsychoPy's default GUI backend).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from toolkit.errors import InputError


@dataclass(frozen=True)
class Answers:
    """What the dialog was given."""

    participant: str
    session: int
    info: dict[str, str]


def ask(title: str, participant: str | None, session: int,
        fields: Sequence[str]) -> Answers | None:
    """Show the dialog; ``None`` when it is cancelled. A session that is not a whole number
    1 or more raises :class:`~toolkit.errors.InputError`."""
    from psychopy import gui

    entries: dict[str, object] = {"participant": participant or "", "session": session,
                                  **{name: "" for name in fields}}
    dialog = gui.DlgFromDict(entries, title=title,
                             order=["participant", "session", *fields])
    if not dialog.OK:
        return None
    try:
        number = int(str(entries["session"]).strip())
    except ValueError:
        number = 0
    if number < 1:
        raise InputError(f"session {entries['session']!r} in the start-up dialog; expected "
                         "a whole number 1 or more")
    return Answers(str(entries["participant"]).strip(), number,
                   {name: str(entries[name]) for name in fields})
