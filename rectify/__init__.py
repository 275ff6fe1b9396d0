"""rectify: metric photo-planes of building facades from single photos.

Data flows one way: load -> camera -> estimate -> quality -> resample -> writers.
See DESIGN.md in the shared folder and the README for conventions.
"""

from __future__ import annotations

__version__ = "0.1.0"
