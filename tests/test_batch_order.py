"""rectify batch schedules the longest facade first (rectify.batch.longest_first)."""
from __future__ import annotations

from rectify.batch import FacadeTask, longest_first
from rectify.project import FacadeEntry, PhotoEntry
from rectify.settings import RasterSettings, SolveSettings


def _task(tmp_path, fid, sizes):
    photos = []
    for k, n in enumerate(sizes):
        path = tmp_path / f"{fid}_{k}.jpg"
        path.write_bytes(b"\0" * n)
        photos.append(PhotoEntry(image=str(path), points=str(tmp_path / f"{fid}.csv")))
    return FacadeTask(facade=FacadeEntry(id=fid, photos=tuple(photos)), cameras={}, raster=RasterSettings(),
                      solve=SolveSettings(), points_frame="raw", out_dir=str(tmp_path / fid), key=fid)


def test_longest_first_by_photo_bytes_mosaics_summed_ties_in_order(tmp_path):
    tasks = [_task(tmp_path, "a", [100]), _task(tmp_path, "b", [300]), _task(tmp_path, "c", [200, 250]),
             _task(tmp_path, "d", [100]), _task(tmp_path, "e", [])]
    missing = FacadeTask(facade=FacadeEntry(id="m", photos=(PhotoEntry(image=str(tmp_path / "gone.jpg"),
                                                                        points="p.csv"),)),
                         cameras={}, raster=RasterSettings(), solve=SolveSettings(), points_frame="raw",
                         out_dir=str(tmp_path / "m"), key="m")
    order = [t.facade.id for t in longest_first(tasks + [missing])]
    assert order == ["c", "b", "a", "d", "e", "m"]
