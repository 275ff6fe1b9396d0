"""Hypothesis strategies shared by the fuzz tests (tests/test_fuzz_*.py): hostile values and
mutations of valid input files."""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

from hypothesis import strategies as st

SAMPLES = Path(__file__).resolve().parent.parent / "samples"

# ---------------------------------------------------------------------------- values
HOSTILE = [
    "1e400",
    "-1e300",
    "1e200",
    "9" * 5000,
    "-" + "9" * 4400,
    "nan",
    "NaN",
    "inf",
    "-Infinity",
    "0x10",
    "1_000",
    "",
    " ",
    "1,5",
    "\u0661\u0662",
    "1e-400",
    "0",
    "-0",
    "1.7976931348623157e308",
    "4.9e-324",
    "1e7",
    "1e8",
    "-1e9",
    "3.3e7",
    "\x00",
    "\u202e",
    '"',
    "'",
    "<",
    "&amp;",
    "]]>",
]
number_text = st.one_of(
    st.sampled_from(HOSTILE),
    st.floats().map(repr),
    st.integers(-(10**30), 10**30).map(str),
    st.floats(-1e4, 1e4).map(lambda f: f"{f:.3f}"),
)
cell = st.one_of(number_text, st.text(max_size=8))


@st.composite
def mutated_lines(draw, text: str, tokens=cell):
    """``text`` with a few of its lines' fields replaced, lines dropped or the text cut."""
    lines = text.splitlines()
    for _ in range(draw(st.integers(1, 4))):
        k = draw(st.integers(0, len(lines) - 1))
        action = draw(st.sampled_from(["field", "field", "field", "drop", "dup", "cut"]))
        if action == "field":
            fields = lines[k].split(",")
            fields[draw(st.integers(0, len(fields) - 1))] = draw(tokens)
            lines[k] = ",".join(fields)
        elif action == "drop" and len(lines) > 1:
            del lines[k]
        elif action == "dup":
            lines.insert(k, lines[k])
        elif action == "cut":
            lines[k] = lines[k][: draw(st.integers(0, len(lines[k])))]
    return "\n".join(lines) + draw(st.sampled_from(["\n", "", "\r\n"]))


@st.composite
def mutated_bytes(draw, data: bytes):
    """``data`` cut short or with a few bytes overwritten (header fields included)."""
    data = bytearray(data)
    for _ in range(draw(st.integers(1, 3))):
        action = draw(st.sampled_from(["cut", "flip", "flip", "splice"]))
        if action == "cut":
            data = data[: draw(st.integers(0, len(data)))]
        elif data:
            at = draw(st.one_of(st.integers(0, min(64, len(data) - 1)), st.integers(0, len(data) - 1)))
            chunk = draw(st.binary(min_size=1, max_size=8))
            if action == "flip":
                data[at : at + len(chunk)] = chunk
            else:
                data[at:at] = chunk
    return bytes(data)


POINTS_CSV = (SAMPLES / "facade_points.csv").read_text()
POINTS_3D = (
    "id,x_px,y_px,E,N,H,sigma_px,sigma_m\nA,100,100,512345.1,5801234.5,40.0,0.5,0.002\n"
    "B,900,100,512354.1,5801234.5,40.0,,\nC,900,700,512354.1,5801234.6,48.0,,\n"
    "D,100,700,512345.1,5801234.4,48.0,,\nE,500,400,512349.6,5801234.5,44.0,,0.003\n"
)
QGIS = (
    "#CRS: \nmapX,mapY,sourceX,sourceY,enable,dX,dY,residual\n0,0,100.5,-100.5,1,0,0,0\n"
    "10,0,900.5,-100.5,1,0,0,0\n10,8,900.5,-700.5,1,0,0,0\n0,8,100.5,-700.5,1,0,0,0\n5,4,500.5,-400.5,0,0,0,0\n"
)
COLUMNS = [
    "id",
    "x_px",
    "y_px",
    "X",
    "Y",
    "E",
    "N",
    "H",
    "role",
    "sigma_px",
    "sigma_m",
    "mapX",
    "mapY",
    "sourceX",
    "sourceY",
    "enable",
    "pixelX",
    "extra",
    "",
]


@st.composite
def free_table(draw):
    delim = draw(st.sampled_from([",", ";", "\t"]))
    header = draw(st.lists(st.sampled_from(COLUMNS), min_size=1, max_size=9))
    rows = draw(st.lists(st.lists(cell, max_size=10), max_size=7))
    return "\n".join(delim.join(r) for r in [header] + rows) + "\n"


LINES = "id,x1_px,y1_px,x2_px,y2_px,direction\nl1,10,20,500,22,h\nl2,12,300,505,310,h\nl3,20,10,25,400,v\n"
DISTANCES = "from,to,distance_m,sigma_m\nA,B,5.25,0.002\nB,C,3.1,\nA,C,6.0,0.003\n"


def _valid_dxf() -> str:
    import ezdxf

    doc = ezdxf.new("R2010")
    doc.header["$INSUNITS"] = 6
    msp = doc.modelspace()
    msp.add_lwpolyline([(0, 0), (2, 0), (2, 1), (0, 1)], close=True, dxfattribs={"layer": "WINDOW"})
    msp.add_lwpolyline([(3, 0), (4, 1), (5, 0)], format="xyb", dxfattribs={"layer": "CRACK"})
    msp.add_text("W7", dxfattribs={"layer": "WINDOW", "insert": (1, 0.5)})
    msp.add_circle((0, 0), 1)
    with tempfile.TemporaryDirectory() as tmp:
        doc.saveas(Path(tmp) / "a.dxf")
        return (Path(tmp) / "a.dxf").read_text()


DXF = _valid_dxf()
DXF_TOKENS = st.one_of(
    cell,
    st.sampled_from(
        [
            "  0",
            "  8",
            " 10",
            " 20",
            " 90",
            " 70",
            "LWPOLYLINE",
            "POLYLINE",
            "VERTEX",
            "SEQEND",
            "FOOBAR",
            "ENDSEC",
            "EOF",
            "SECTION",
        ]
    ),
)


@st.composite
def mutated_dxf(draw):
    lines = DXF.splitlines()
    start = lines.index("ENTITIES")  # mutate where the elements are, mostly
    for _ in range(draw(st.integers(1, 5))):
        k = draw(st.one_of(st.integers(start, len(lines) - 1), st.integers(0, len(lines) - 1)))
        action = draw(st.sampled_from(["set", "set", "drop", "insert", "cut"]))
        if action == "set":
            lines[k] = draw(DXF_TOKENS)
        elif action == "drop":
            del lines[k]
        elif action == "insert":
            lines.insert(k, draw(DXF_TOKENS))
        else:
            lines = lines[:k]
            break
    return "\n".join(lines) + "\n"


PROJECT = """[project]
name = "fuzz"
scale = {scale}
gsd = {gsd}
tolerance = {tolerance}

[[camera]]
id = "cam"
file = {camera}

[[facade]]
id = {facade}
photo = "photo.jpg"
points = "points.csv"
camera = "cam"
"""
toml_value = st.one_of(
    number_text,
    st.text(max_size=6).map(json.dumps),
    st.sampled_from(
        [
            '"1:50"',
            '"1:0"',
            '"2.5gsd"',
            "[1, 2]",
            "{a = 1}",
            "true",
            '"../x"',
            '"/etc/passwd"',
            '"~/x"',
            "1979-05-27",
            '"camera.json"',
            '"preset:pentax-kx"',
            '"south"',
            '"a/b"',
            '"con"',
            "0.005",
            "-1",
            "inf",
            "nan",
        ]
    ),
)

# ---------------------------------------------------------------------------- [building]
#: A project that loads (the [building] test mutates only its [building] table)
PROJECT_SOUTH = """[project]
name = "fuzz"
scale = "1:50"

[[camera]]
id = "cam"
file = "camera.json"

[[facade]]
id = "south"

[[facade.photo]]
image = "photo.jpg"
points = "points.csv"
camera = "cam"
"""
BUILDING = """
[building]
footprint = {footprint}
height = {height}
base = {base}

[[building.wall]]
facade = "south"
edge = {edge}
x_offset = {x_offset}
"""
#: TOML numbers (and a few non-numbers) for site coordinates: UTM-sized, beyond the bounds,
#: long integers, infinities
toml_coordinate = st.one_of(
    st.sampled_from(
        [
            "0",
            "12",
            "8",
            "-0.0",
            "32512345.5",
            "5801234.25",
            "1e8",
            "1.0000001e8",
            "1e200",
            "-1e300",
            "1e400",
            "inf",
            "-inf",
            "nan",
            "9" * 400,
            "-" + "9" * 5000,
            "true",
            '"12"',
            "[]",
        ]
    ),
    st.floats(-1e9, 1e9).map(repr),
    st.integers(-(10**30), 10**30).map(str),
)
toml_footprint = st.one_of(
    st.lists(st.tuples(toml_coordinate, toml_coordinate), max_size=6).map(
        lambda pts: "[" + ", ".join(f"[{x}, {y}]" for x, y in pts) + "]"
    ),
    st.lists(st.tuples(toml_coordinate, toml_coordinate), min_size=4, max_size=4).map(
        lambda pts: (
            "[[0, 0], [12, 0], [12, 8], [0, 8]]"
            if not pts
            else "[" + ", ".join(f"[{x}, {y}]" for x, y in [("0", "0"), pts[1], ("12", "8"), ("0", "8")]) + "]"
        )
    ),
    toml_value,
)
project_with_building = st.builds(
    lambda footprint, height, base, edge, x_offset: (
        PROJECT_SOUTH + BUILDING.format(footprint=footprint, height=height, base=base, edge=edge, x_offset=x_offset)
    ),
    toml_footprint,
    st.one_of(toml_coordinate, st.just("6.0")),
    st.one_of(toml_coordinate, st.just("0")),
    st.sampled_from(["[0, 1]", "[1, 0]", "[0, 2]", "[3, 0]", "[0, 99999999999999999999]", "[]", '"a"']),
    st.one_of(toml_coordinate, st.just("0.5")),
)
