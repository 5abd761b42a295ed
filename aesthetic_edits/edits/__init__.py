# SPDX-License-Identifier: GPL-3.0-or-later
"""The built-in aesthetic edits. A new edit is one module here and one registration line below."""

from ..properties import register_edit
from .amplitude import Amplitude
from .contacts import Contacts
from .extent import Extent
from .succession import Succession
from .tension import Tension

register_edit(Succession)
register_edit(Amplitude)
register_edit(Extent)
register_edit(Tension)
register_edit(Contacts)

__all__ = ["Amplitude", "Contacts", "Extent", "Succession", "Tension"]
