"""The database images of a run are read once before it starts, so that a corrupt one is named up front.

A stage (the retriever's build) would otherwise meet it halfway through and stop the whole run.
A few unreadable views are left out with a warning that names each file; when more than
:data:`MAX_SKIPPED_FRACTION` of the database is unreadable the run is refused: then the folder is
wrong or the copy is broken, and a run on what is left would not be the run the user asked for.
"""

from __future__ import annotations

import logging

from ..errors import UserError
from ..io.errors import FormatError
from ..types import View

log = logging.getLogger("lsgsfw")

#: at most this fraction of the database (but always one view) may be skipped as unreadable
MAX_SKIPPED_FRACTION = 0.1


class UnreadableDatabaseError(UserError):
    """Too many database images cannot be read for the run to go on without them."""


def readable_database(views: list[View], max_skipped_fraction: float = MAX_SKIPPED_FRACTION) -> list[View]:
    """``views`` without those whose image cannot be read (each named in a warning).

    Raises:
        UnreadableDatabaseError: more than ``max(1, max_skipped_fraction * len(views))`` views, or
            all of them, are unreadable; the message names the first files.
    """
    readable, problems = [], []
    for view in views:
        try:
            view.load_image()
        except (FormatError, OSError) as error:  # decode failures, wrong sizes, unreadable files
            problems.append(str(error))
            continue
        readable.append(view)
    if not problems:
        return views
    allowed = max(1, int(max_skipped_fraction * len(views)))
    if len(problems) > allowed or not readable:
        shown = "; ".join(problems[:3]) + (f"; and {len(problems) - 3} more" if len(problems) > 3 else "")
        raise UnreadableDatabaseError(
            f"{len(problems)} of {len(views)} database images cannot be read (at most {allowed} may be skipped): {shown}"
        )
    for problem in problems:
        log.warning("database image skipped: %s", problem)
    return readable


__all__ = ["MAX_SKIPPED_FRACTION", "UnreadableDatabaseError", "readable_database"]
