"""Tests for rectify.formats.points_csv (and read_points): our CSV files, errors, round trips, 3D points."""

from __future__ import annotations

import os

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rectify.errors import InputFileError, OutputError, PointsError, RectifyError
from rectify.formats import read_points
from rectify.formats.points_csv import read_pixels, write_points_csv
from rectify.formats.qgis_points import write_qgis_points
from rectify.points import ControlPoint, PointSet
from rectify.spatial.facade_plane import fit_facade_plane
from rectify.synthetic.relief import facade_to_world, relief_scene, relief_shot, world_plane

BASIC = """\
# facade A, measured 2024-05-01
id,x_px,y_px,X,Y,role,sigma_px,sigma_m
P1,10.5,20.25,0.0,0.0,,0.5,
P2,1000,22,10.0,0.0,control,,0.002

P3,990.5,700,10.0,7.0,CHECK,,
P4,12,710,0.0,7.0,control,1,0.003
P5,500,360,5.0,3.5,Control,,
P6,501,361,5.0,3.5,off,,
"""


def write(tmp_path, text, name="points.csv", mode="w"):
    p = tmp_path / name
    if mode == "wb":
        p.write_bytes(text)
    else:
        p.write_text(text, encoding="utf-8")
    return p


def test_read_basic_csv(tmp_path):
    ps = read_points(write(tmp_path, BASIC))
    assert ps.ids == ("P1", "P2", "P3", "P4", "P5", "P6")
    assert [p.role for p in ps] == ["control", "control", "check", "control", "control", "off"]
    p1 = ps.get("P1")
    assert (p1.u, p1.v, p1.X, p1.Y, p1.sigma_px, p1.sigma_m, p1.line) == (10.5, 20.25, 0.0, 0.0, 0.5, None, 3)
    assert ps.get("P3").line == 6 and ps.get("P4").sigma_m == 0.003
    assert ps.uv().shape == (4, 2) and ps.XY("check").tolist() == [[10.0, 7.0]]
    assert ps.uv("all").shape == (6, 2) and ps.uv("off").tolist() == [[501.0, 361.0]]
    assert len(ps.control) == 4 and len(ps.check) == 1 and ps.plane is None
    assert ps.source.endswith("points.csv")


@pytest.mark.parametrize(
    "text",
    [
        " ID ; X_PX ; Y_PX ; x ; y\nA;1,5;2;0;0\nB;3;4;1;0\nC;5;6;1;1\nD;7;9;0;1\n",
        "id\tx_px\ty_px\tX\tY\nA\t1.5\t2\t0\t0\nB\t3\t4\t1\t0\nC\t5\t6\t1\t1\nD\t7\t9\t0\t1\n",
        "\ufeffid, x_px, y_px, X, Y\r\nA, 1.5, 2, 0, 0\r\nB, 3, 4, 1, 0\r\nC, 5, 6, 1, 1\r\nD, 7, 9, 0, 1\r\n",
        'Y,X,y_px,x_px,id,note\n0,0,2,1.5,"A",x\n0,1,4,3,B,\n1,1,6,5,C,\n1,0,9,7,D,"a, b"\n',
    ],
)
def test_delimiters_case_order_bom_and_decimal_comma(tmp_path, text):
    ps = read_points(write(tmp_path, text))
    assert ps.ids == ("A", "B", "C", "D")
    np.testing.assert_array_equal(ps.uv(), [[1.5, 2], [3, 4], [5, 6], [7, 9]])
    np.testing.assert_array_equal(ps.XY(), [[0, 0], [1, 0], [1, 1], [0, 1]])


GOOD_TAIL = "B,3,4,1,0\nC,5,6,1,1\nD,7,9,0,1\nE,8,9,2,1\n"


@pytest.mark.parametrize(
    "text, needles",
    [
        ("", ["empty"]),
        ("# only a comment\n\n", ["only comments"]),
        ("id,x_px,X,Y\nA,1,0,0\n", ["line 1", "y_px", "missing", "found id, x_px, X, Y", "required"]),
        ("P1,10,20,0,0\nP2,30,20,1,0\n", ["line 1", "looks like data", "header"]),
        ("id,x_px,y_px\nA,1,2\n", ["line 1", "X, Y", "E, N, H"]),
        ("id,x_px,y_px,X,Y\n", ["no points"]),
        ("id,x_px,y_px,X,Y\nA,1,abc,0,0\n" + GOOD_TAIL, ["line 2", "y_px", "'abc'", "not a number"]),
        ("id,x_px,y_px,X,Y\nA,1,2,nan,0\n" + GOOD_TAIL, ["line 2", "X", "finite"]),
        ("id,x_px,y_px,X,Y\nA,1,2,0,-inf\n" + GOOD_TAIL, ["line 2", "Y", "finite"]),
        ("id,x_px,y_px,X,Y\nA,1,2,0,1e999\n" + GOOD_TAIL, ["line 2", "finite"]),
        ("id,x_px,y_px,X,Y\n,1,2,0,0\n" + GOOD_TAIL, ["line 2", "id is empty"]),
        ("id,x_px,y_px,X,Y\nA,1,2,0,0\n" + GOOD_TAIL + "B,1,1,1,1\n", ["line 7", "'B'", "line 3", "unique"]),
        ("id,x_px,y_px,X,Y,role\nA,1,2,0,0,chek\n" + GOOD_TAIL, ["line 2", "'chek'", "control, check, off"]),
        ("id,x_px,y_px,X,Y,sigma_px\nA,1,2,0,0,0\n" + GOOD_TAIL, ["line 2", "sigma_px", "positive"]),
        ("id,x_px,y_px,X,Y,sigma_m\nA,1,2,0,0,-0.01\n" + GOOD_TAIL, ["line 2", "sigma_m", "positive"]),
        ("id,x_px,y_px,X,Y\nA,1,2,0,0,5\n" + GOOD_TAIL, ["line 2", "6 values", "5 columns", "decimal comma"]),
        ("id,x_px,y_px,X,Y\nA,1,2,0\n" + GOOD_TAIL, ["line 2", "Y", "empty", "4 values"]),
        (
            "id,x_px,y_px,X,Y,role\nA,1,2,0,0,check\nB,3,4,1,0\nC,5,6,1,1\nD,7,9,0,1,off\nE,1,1,1,1\n",
            ["3 control point", "1 check", "1 off", "at least 4", "check points do not count"],
        ),
        ("id,x_px,y_px,X,Y,x\nA,1,2,0,0,0\n", ["line 1", "x", "more than once"]),
        ('id,x_px,y_px,X,Y\n"A,1,2,0,0\n' + GOOD_TAIL, ["line 2"]),
    ],
)
def test_bad_files_are_refused_with_file_line_and_advice(tmp_path, text, needles):
    path = write(tmp_path, text, name="facade_a.csv")
    with pytest.raises(PointsError) as info:
        read_points(path)
    msg = str(info.value)
    assert "facade_a.csv" in msg and isinstance(info.value, RectifyError) and isinstance(info.value, ValueError)
    for needle in needles:
        assert needle in msg, (needle, msg)


def test_missing_or_unreadable_file(tmp_path):
    with pytest.raises(InputFileError, match="not found"):
        read_points(tmp_path / "nope.csv")
    with pytest.raises(InputFileError, match="folder"):
        read_points(tmp_path)
    with pytest.raises(PointsError, match="binary"):
        read_points(write(tmp_path, b"\x89PNG\r\n\x00\x00", name="x.csv", mode="wb"))
    with pytest.raises(InputFileError):
        read_pixels(tmp_path / "nope.csv")


def test_latin1_file_is_read(tmp_path):
    text = "id,x_px,y_px,X,Y\nFenster-ä,1,2,0,0\n" + GOOD_TAIL
    ps = read_points(write(tmp_path, text.encode("latin-1"), mode="wb"))
    assert ps.ids[0] == "Fenster-ä"


def test_inputs_are_never_modified(tmp_path):
    path = write(tmp_path, BASIC)
    before = (path.read_bytes(), os.stat(path).st_mtime_ns)
    ps = read_points(path)
    ps.with_roles({"P6": "control"})
    write_points_csv(tmp_path / "copy.csv", ps)
    assert (path.read_bytes(), os.stat(path).st_mtime_ns) == before


def test_check_inside_names_line_numbers(tmp_path):
    ps = read_points(write(tmp_path, BASIC))
    with pytest.raises(PointsError, match=r"P2 \(x_px=1000, y_px=22, line 4\)"):
        ps.check_inside(800, 800)


# ----------------------------------------------------------------- CSV round trip

ids_st = (
    st.text(st.characters(codec="utf-8", categories=("L", "N", "P", "S", "Zs")), min_size=1, max_size=12)
    .map(str.strip)
    .filter(bool)
)
num = st.floats(-1e7, 1e7, allow_nan=False)
point_st = st.tuples(
    num,
    num,
    num,
    num,
    st.sampled_from(["control", "check", "off"]),
    st.none() | st.floats(1e-6, 100),
    st.none() | st.floats(1e-6, 100),
)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.lists(ids_st, min_size=4, max_size=12, unique=True), st.data())
def test_points_csv_round_trip(tmp_path, ids, data):
    rows = [data.draw(point_st) for _ in ids]
    roles = ["control"] * 4 + [r[4] for r in rows[4:]]
    pts = tuple(
        ControlPoint(i, r[0], r[1], r[2], r[3], role=role, sigma_px=r[5], sigma_m=r[6])
        for i, r, role in zip(ids, rows, roles)
    )
    ps = PointSet(pts, source="mem")
    path = tmp_path / "rt.csv"
    write_points_csv(path, ps)
    back = read_points(path)
    strip = [dataclass_tuple(p) for p in back]
    assert strip == [dataclass_tuple(p) for p in ps]


def dataclass_tuple(p):
    return (p.id, p.u, p.v, p.X, p.Y, p.role, p.sigma_px, p.sigma_m, p.enh)


def test_write_is_atomic_and_replaces(tmp_path):
    ps = read_points(write(tmp_path, BASIC))
    out = tmp_path / "out.csv"
    out.write_text("old")
    write_points_csv(out, ps)
    assert out.read_text().count("\n") == 8 and sorted(os.listdir(tmp_path)) == ["out.csv", "points.csv"]
    with pytest.raises(OutputError):
        write_points_csv(tmp_path / "no_such_dir" / "x.csv", ps)
    with pytest.raises(OutputError):
        write_qgis_points(ps, tmp_path / "no_such_dir" / "x.points")


def test_id_starting_with_hash_survives(tmp_path):
    ps = PointSet.from_arrays(
        np.eye(4, 2) + [[0, 0]] * 4 + np.arange(4)[:, None],
        np.arange(8.0).reshape(4, 2),
        ids=["#1", 'a "q"', "b;c", "d,e"],
    )
    write_points_csv(tmp_path / "h.csv", ps)
    assert read_points(tmp_path / "h.csv").ids == ps.ids


def test_points_extension_with_our_csv_is_read_as_csv(tmp_path):
    ps = read_points(write(tmp_path, BASIC, name="facade.points"))
    assert ps.ids[0] == "P1"


def test_qgis_writes_check_points_disabled(tmp_path):
    ps = read_points(write(tmp_path, BASIC))
    write_qgis_points(ps, tmp_path / "a.points")
    back = read_points(tmp_path / "a.points")
    assert [p.role for p in back] == ["control", "control", "off", "control", "control", "off"]


# ----------------------------------------------------------------------- pixels


def test_read_pixels(tmp_path):
    got = read_pixels(write(tmp_path, "ID,X_PX,Y_PX,comment\n# a\nw1, 10.5 ,20,left\nw2,30,40\n"))
    assert got == [("w1", 10.5, 20.0), ("w2", 30.0, 40.0)]
    assert read_pixels(write(tmp_path, BASIC))[0] == ("P1", 10.5, 20.25)
    for text, needle in [
        ("id,x_px\nw1,1\n", "y_px"),
        ("id,x_px,y_px\nw1,1,2\nw1,3,4\n", "line 3.*line 2"),
        ("id,x_px,y_px\nw1,1,inf\n", "line 2.*finite"),
        ("id,x_px,y_px\n", "no points"),
        ("id;x_px;y_px\nw1;1;2,3,4\n", "line 2.*not a number"),
    ]:
        with pytest.raises(PointsError, match=needle):
            read_pixels(write(tmp_path, text, name="px.csv"))


# ------------------------------------------------------------- surveyed 3D points


def survey(azimuth=35.0, inside=False, n=8, seed=0):
    """A vertical wall in site coordinates and an upright photo of it from outside (or inside).

    Returns ENH (n, 3), true facade XY (n, 2), photo pixels uv (n, 2), outside normal (3,).
    """
    rng = np.random.default_rng(seed)
    a = np.radians(azimuth)
    x, up = np.array([np.sin(a), np.cos(a), 0.0]), np.array([0.0, 0.0, 1.0])
    normal = np.cross(x, up)
    XY = np.c_[rng.uniform(0, 15, n), rng.uniform(0, 9, n)]
    P = np.array([2500.0, 7300.0, 212.0]) + XY[:, :1] * x + XY[:, 1:] * up
    cam = P.mean(axis=0) + (-1 if inside else 1) * 20 * normal
    z = (P.mean(axis=0) - cam) / 20
    yd = -up
    xr = np.cross(yd, z)
    c = (P - cam) @ np.stack([xr, yd, z]).T
    uv = np.c_[1200 * c[:, 0] / c[:, 2] + 2000, 1200 * c[:, 1] / c[:, 2] + 1500]
    return P, XY, uv, normal


def enh_csv(P, uv, roles=None, extra=""):
    roles = roles or ["control"] * len(P)
    return "id,x_px,y_px,E,N,H,role\n" + "".join(
        f"s{i},{float(u)!r},{float(v)!r},{float(e)!r},{float(n)!r},{float(h)!r},{r}\n"
        for i, ((u, v), (e, n, h), r) in enumerate(zip(uv, P, roles))
    )


@pytest.mark.parametrize("inside", [False, True])
def test_enh_points_get_facade_coordinates(tmp_path, inside):
    P, XY, uv, normal = survey(inside=inside)
    P[7] += 0.5 * normal  # a blunder 0.5 m in front of the wall, switched off
    roles = ["control"] * 6 + ["check", "off"]
    ps = read_points(write(tmp_path, enh_csv(P, uv, roles)))
    assert ps.plane is not None and ps.plane.n_points == 6  # neither the check nor the off point is fitted
    assert ps.plane_ids == ("s0", "s1", "s2", "s3", "s4", "s5") and ps.plane_method == "robust fit"
    # X runs left to right as seen by the camera; origin at the leftmost / lowest fitted point
    X = XY[:6, 0].max() - XY[:, 0] if inside else XY[:, 0] - XY[:6, 0].min()
    np.testing.assert_allclose(ps.XY("all"), np.c_[X, XY[:, 1] - XY[:6, 1].min()], rtol=0, atol=1e-9)
    d = [p.out_of_plane_m for p in ps]
    np.testing.assert_allclose(d[:7], 0, atol=1e-9)
    assert d[7] == pytest.approx(-0.5 if inside else 0.5, abs=1e-9)  # the normal points to the camera
    assert ps.get("s0").enh == tuple(P[0])
    assert ps.ENH("check").shape == (1, 3)
    ref = fit_facade_plane(P[:6], uv[:6])  # the plane facade_plane fits to the control points alone
    np.testing.assert_allclose(ps.XY("all"), ref.to_plane(P)[0], rtol=0, atol=1e-12)


def test_enh_round_trip_keeps_x_y_even_after_roles_change(tmp_path):
    P, XY, uv, _ = survey(n=10, seed=3)
    P = P + np.random.default_rng(1).normal(0, 0.004, P.shape)
    ps = read_points(write(tmp_path, enh_csv(P, uv)))
    changed = ps.with_roles({"s2": "off", "s3": "check"})  # plane not refitted: X, Y stay
    for original in (ps, changed):
        write_points_csv(tmp_path / "rt.csv", original)
        text = (tmp_path / "rt.csv").read_text()
        assert "id,x_px,y_px,E,N,H,X,Y,role,sigma_px,sigma_m" in text
        back = read_points(tmp_path / "rt.csv")
        assert [dataclass_tuple(p) for p in back] == [dataclass_tuple(p) for p in original]
        # the plane's offset along its normal is refitted to the current control points (check
        # points never define it): exact when the roles are unchanged, a millimetre otherwise
        np.testing.assert_allclose(
            [p.out_of_plane_m for p in back],
            [p.out_of_plane_m for p in original],
            atol=1e-9 if original is ps else 2e-3,
        )
        for k in ("x_axis", "y_axis", "normal"):
            np.testing.assert_allclose(getattr(back.plane, k), getattr(ps.plane, k), atol=1e-9)
        np.testing.assert_allclose(back.plane.origin, ps.plane.origin, rtol=0, atol=1e-9 if original is ps else 2e-3)


def test_enh_and_xy_inconsistent_are_refused(tmp_path):
    P, XY, uv, _ = survey(n=8, seed=4)
    ps = read_points(write(tmp_path, enh_csv(P, uv)))
    write_points_csv(tmp_path / "both.csv", ps)
    lines = (tmp_path / "both.csv").read_text().splitlines()
    f = lines[5].split(",")  # point s3 on line 6
    f[7] = repr(float(f[7]) + 0.05)  # its Y edited by 5 cm
    lines[5] = ",".join(f)
    (tmp_path / "both.csv").write_text("\n".join(lines) + "\n")
    with pytest.raises(PointsError) as info:
        read_points(tmp_path / "both.csv")
    msg = str(info.value)
    for needle in ("both.csv", "line 6", "s3", "disagree", "delete X, Y"):
        assert needle in msg
    # X, Y on some lines only
    lines = (tmp_path / "both.csv").read_text().splitlines()
    f = lines[3].split(",")
    f[6] = f[7] = ""
    lines[3] = ",".join(f)
    (tmp_path / "both.csv").write_text("\n".join(lines) + "\n")
    with pytest.raises(PointsError, match="line 4: some points give X, Y and others do not"):
        read_points(tmp_path / "both.csv")


@pytest.mark.parametrize(
    "edit, needle",
    [
        (lambda P: P[:, :1] * [[1, 1, 0]] + [[0, 0, 5]], "collinear"),  # all on one line
        (lambda P: P, None),
    ],
)
def test_enh_degenerate_plane_names_the_file(tmp_path, edit, needle):
    P, XY, uv, _ = survey(n=6)
    path = write(tmp_path, enh_csv(edit(P), uv), name="wall3d.csv")
    if needle is None:
        assert read_points(path).plane is not None
    else:
        with pytest.raises(PointsError, match=rf"wall3d\.csv: .*{needle}"):
            read_points(path)


def test_enh_missing_column_and_bad_value(tmp_path):
    with pytest.raises(PointsError, match=r"line 1: column\(s\) H missing"):
        read_points(write(tmp_path, "id,x_px,y_px,E,N\na,1,2,3,4\n"))
    P, _, uv, _ = survey()
    text = enh_csv(P, uv).replace(repr(float(P[2, 2])), "twelve")
    with pytest.raises(PointsError, match="line 4: column H has 'twelve'"):
        read_points(write(tmp_path, text))


@pytest.mark.parametrize(
    "column, value", [("sigma_px", "1e-300"), ("sigma_m", "1e-300"), ("sigma_px", "1e6"), ("sigma_m", "5000")]
)
def test_absurd_precision_refused_with_file_line_point_and_range(tmp_path, column, value):
    path = tmp_path / "p.csv"
    path.write_text(f"id,x_px,y_px,X,Y,{column}\nA,1,2,0,0,{value}\n" + GOOD_TAIL)
    with pytest.raises(PointsError) as err:
        read_points(path)
    msg = str(err.value)
    for fragment in (f"{path}, line 2", "point A", column, value, "sane range"):
        assert fragment in msg, (fragment, msg)


def test_control_point_refuses_absurd_precision():
    with pytest.raises(PointsError, match="point a: sigma_m is 1e-300 m, outside the sane range"):
        ControlPoint("a", 0, 0, 0, 0, sigma_m=1e-300)


def _relief_rows(planted=(), roles=None, noise_m=0.001):
    """A points CSV of the relief scene's targets (E, N, H with 1 mm noise, exact pixels), plus
    check points ``planted`` (id, X, Y, Z metres in front of the wall)."""
    scene, shot, wp = relief_scene(), relief_shot("moderate"), world_plane(30.0)
    ids = list(scene.targets) + [p[0] for p in planted]
    XYZ = np.vstack([scene.target_xyz(), np.array([p[1:] for p in planted], float).reshape(-1, 3)])
    ENH = facade_to_world(XYZ, wp)
    ENH[: len(scene.targets)] += np.random.default_rng(0).normal(0, noise_m, (len(scene.targets), 3))
    uv = shot.project(XYZ)[0]
    roles = {**{p[0]: "check" for p in planted}, **(roles or {})}
    return "id,x_px,y_px,E,N,H,role\n" + "".join(
        f"{i},{float(u[0])!r},{float(u[1])!r},{float(e[0])!r},{float(e[1])!r},{float(e[2])!r},{roles.get(i, 'control')}\n"
        for i, u, e in zip(ids, uv, ENH)
    )


def test_check_points_off_the_plane_do_not_move_it(tmp_path):
    plain = read_points(write(tmp_path, _relief_rows(), name="plain.csv"))
    planted = [("C1", 1.0, 1.0, 0.5), ("C2", 6.5, 4.5, 0.5), ("C3", 2.0, 5.0, -0.3)]
    with_checks = read_points(write(tmp_path, _relief_rows(planted), name="checks.csv"))
    assert with_checks.plane == plain.plane  # bit for bit
    assert with_checks.plane_ids == plain.plane_ids
    for p in plain:
        q = with_checks.get(p.id)
        assert (q.X, q.Y, q.out_of_plane_m) == (p.X, p.Y, p.out_of_plane_m)
    d = {p.id: p.out_of_plane_m for p in with_checks.check}
    assert d["C1"] == pytest.approx(0.5, abs=0.005) and d["C3"] == pytest.approx(-0.3, abs=0.005)


def test_a_written_relief_set_reads_back_with_its_plane(tmp_path):
    """E, N, H with X, Y, as write_points_csv writes them, of a facade with balconies: the
    balcony fronts' X, Y are projections too and must not tilt the plane read back."""
    first = read_points(write(tmp_path, _relief_rows(), name="enh.csv"))
    out = tmp_path / "both.csv"
    write_points_csv(out, first)
    again = read_points(out)
    for p in first:
        q = again.get(p.id)
        assert q.X == pytest.approx(p.X, abs=1e-6) and q.Y == pytest.approx(p.Y, abs=1e-6)
        assert q.out_of_plane_m == pytest.approx(p.out_of_plane_m, abs=1e-6)


def test_robust_plane_leaves_out_balcony_fronts_and_plane_ids_override(tmp_path):
    path = write(tmp_path, _relief_rows())
    robust = read_points(path)
    assert robust.plane_method == "robust fit" and robust.plane_ids == tuple(f"W{i}" for i in range(1, 11))
    d = {p.id: p.out_of_plane_m for p in robust}
    assert max(abs(d[f"W{i}"]) for i in range(1, 11)) < 0.004
    assert d["B1"] == pytest.approx(0.5, abs=0.005) and d["B4"] == pytest.approx(1.0, abs=0.005)
    given = read_points(path, plane_ids=["W1", "W3", "W6", "W8"])
    assert given.plane_method == "given" and given.plane_ids == ("W1", "W3", "W6", "W8")
    assert given.plane is not None and given.plane.n_points == 4
    assert abs(given.get("B3").out_of_plane_m - 1.0) < 0.005


@pytest.mark.parametrize(
    "ids, fragments",
    [
        (["W1", "W3", "X9"], ["X9", "not in"]),
        (["W1", "W3", "W1"], ["W1", "twice"]),
        (["W1", "W3"], ["at least 3"]),
        (["W1", "W4", "W6"], ["collinear"]),  # three wall targets on one vertical line
        (["W1", "W3", "C1"], ["C1", "check point"]),
    ],
)
def test_bad_plane_ids_are_refused(tmp_path, ids, fragments):
    path = write(tmp_path, _relief_rows([("C1", 1.0, 1.0, 0.5)], noise_m=0.0))
    with pytest.raises(PointsError) as e:
        read_points(path, plane_ids=ids)
    for f in fragments:
        assert f in str(e.value), str(e.value)


def test_plane_ids_need_points_in_e_n_h(tmp_path):
    path = write(tmp_path, "id,x_px,y_px,X,Y\na,0,0,0,0\nb,10,0,1,0\nc,10,10,1,1\nd,0,10,0,1\n")
    with pytest.raises(PointsError, match="E, N, H"):
        read_points(path, plane_ids=["a", "b", "c"])
