# SPDX-License-Identifier: GPL-3.0-or-later
"""`python -m aesthetic_edits_launcher ...`: the console entry point, as the batch pool starts each shot."""

from . import console

console()
