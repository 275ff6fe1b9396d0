"""Projects: the project file, the batch that rectifies its facades, and the process pool.

- :mod:`rectify.batch.project_file` -- the project file's schema and the strict reading of its tables;
- :mod:`rectify.batch.project` -- the project TOML read into checked, frozen settings and entries;
- :mod:`rectify.batch.schedule` -- facades ordered longest first by a cost from photo headers;
- :mod:`rectify.batch.pool` -- the fork server, local and Dask workers;
- :mod:`rectify.batch.state` -- a facade's key and its state file: what is up to date;
- :mod:`rectify.batch.facade` -- one facade's picklable task and its run (what every executor runs);
- :mod:`rectify.batch.building` -- the 3D model of the ``[building]`` from the rectified facades;
- :mod:`rectify.batch.runner` -- the facades into the output folder, the model step, and the project report.
"""
