# SPDX-License-Identifier: GPL-3.0-or-later
"""`make bench`: timings of the mapping round trip and the edits against Blender's own operators."""
