"""Output writers, one module per output: GeoTIFF (:mod:`~rectify.writers.geotiff`), PNG/JPEG +
world file (:mod:`~rectify.writers.raster_view`), DXF drawings (:mod:`~rectify.writers.dxf`) and
the HTML report (:mod:`~rectify.writers.report_html`; the JSON report, read back by several
of these, is a format: :mod:`rectify.formats.report_json`).

Import the module you need: nothing is re-exported here, so that ``import rectify.writers.x``
loads only x's dependencies (rasterio, ezdxf) and the CLI starts quickly.
"""
