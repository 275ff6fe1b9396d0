"""rectify: metric photo-planes of building facades from single photos.

Data flows one way: load -> camera -> estimate -> quality -> resample -> writers.
See docs/ARCHITECTURE.md for the rooms and the conventions, and the README for the commands.
"""

from __future__ import annotations

__version__ = "0.1.0"
