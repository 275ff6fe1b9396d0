"""Projects: the project file, the batch that rectifies its facades, and the process pool.

- :mod:`rectify.batch.project_file` -- the project file's schema and the strict reading of its tables;
- :mod:`rectify.batch.project` -- the project TOML read into checked, frozen settings and entries;
- :mod:`rectify.batch.schedule` -- facades ordered longest first by a cost from photo headers;
- :mod:`rectify.batch.pool` -- the fork server, local and Dask workers;
- :mod:`rectify.batch.runner` -- one facade after another into the output folder, and the project report.
"""
