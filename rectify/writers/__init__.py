"""Output writers, one module per output: GeoTIFF (:mod:`~rectify.writers.geotiff`), PNG/JPEG +
world file (:mod:`~rectify.writers.raster_view`), DXF drawings (:mod:`~rectify.writers.dxf`) and
the reports (:mod:`~rectify.writers.report_json`, :mod:`~rectify.writers.report_html`).

Import the module you need: nothing is re-exported here, so that ``import rectify.writers.x``
loads only x's dependencies (rasterio, ezdxf) and the CLI starts quickly.
"""
