"""Drawing sheets at scale (PDF, reportlab): :mod:`~rectify.writers.sheet.pdf` writes a facade's
sheets (:func:`~rectify.writers.sheet.pdf.sheet_from_report`), :mod:`~rectify.writers.sheet.cover`
a project's cover; :mod:`~rectify.writers.sheet.layout` is the paper and tiling maths,
:mod:`~rectify.writers.sheet.data` what a report says, :mod:`~rectify.writers.sheet.draw` and
:mod:`~rectify.writers.sheet.points` the drawing of the sheet and of the point-table page."""
