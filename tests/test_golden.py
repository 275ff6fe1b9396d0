"""Golden outputs: every ``rectify`` command still writes what it wrote when the goldens were
recorded (before the refactor of the internals).

All commands of :data:`golden_outputs.RUNS` run once, through the public click CLI, in a
module-scoped folder; each output file is then compared with its summary in
``tests/data/golden/<run>.json``, one test per run (exit code, stdout, stderr, the set of
files written) and one per output file, so a failure names what changed and prints the
first differing JSON path with both values.

Rules (:func:`golden_outputs.compare`): JSON numbers within 1e-9 relative (1e-12 absolute
near zero), same keys, strings and list lengths; DXF entity lists, PDF text and page sizes,
HTML digests equal. Rasters are bit-identical (sha256 of the pixels) **here**, i.e. when the
platform facts recorded with the goldens (machine, OS, OpenCV, NumPy, Pillow, GDAL) are this
machine's; on another platform or library build only their shape, dtype and metadata must
be equal and their thumbnails agree within one grey level, float rasters within 1e-3 of the
band's range (JPEG codecs and OpenCV's remap may round differently there). ``test_platform``
says (as a skip) which mode is in use.

When an output is meant to change, re-record (see the docstring of golden_outputs.py).
All of it takes about 5-10 s on one core; under ``pytest -n 2`` both workers may get some of
these tests, and then each makes the outputs once.
"""

from __future__ import annotations

import json

import pytest
from golden_outputs import GOLDEN_DIR, OPTIONAL, RUNS, compare, load_golden, missing_optional, platform_facts, run_all

MISSING = missing_optional()
RECORDED = {name: load_golden(name) for name in RUNS}
STRICT = load_golden("platform") == platform_facts()
HOW_TO = "(if this change is intended, re-record: PYTHONPATH=. python tests/golden_outputs.py --record)"


@pytest.fixture(scope="module")
def outputs(tmp_path_factory):
    """Every run's summary, made once; round-tripped through JSON like the recorded ones
    (tuples become lists)."""
    root = tmp_path_factory.mktemp("golden")
    results = run_all(root, names=[n for n in RUNS if n not in MISSING])
    return json.loads(json.dumps(results))


def _skip_if_optional(run: str) -> None:
    if run in MISSING:
        pytest.importorskip(MISSING[run], reason=f"`{run}` needs the optional package {MISSING[run]}")


def _fail_on(diffs: list[str], what: str) -> None:
    if diffs:
        mode = "bit-identical rasters" if STRICT else "tolerant rasters (other platform)"
        pytest.fail(
            f"{what} changed ({mode}); first difference:\n  " + "\n  ".join(diffs) + f"\n{HOW_TO}", pytrace=False
        )


def test_platform():
    """Not a check: says, as a skip, when the rasters are compared tolerantly."""
    recorded, here = load_golden("platform"), platform_facts()
    if not STRICT:
        pytest.skip(f"rasters compared tolerantly: recorded on {recorded}, running on {here}")


def test_inputs(outputs):
    """The inputs are what they were: otherwise every output below differs for that reason
    (the samples, or rectify.synthetic, changed) and not because the refactor changed it."""
    expected = load_golden("inputs")
    for run in MISSING:
        expected.pop(OPTIONAL[run][1], None)
    _fail_on(compare(expected, outputs["inputs"], "$inputs", STRICT), "the generated inputs")


@pytest.mark.parametrize("run", list(RUNS))
def test_cli(outputs, run):
    """Arguments, exit code, stdout and stderr (paths normalised) and the names of the files written."""
    _skip_if_optional(run)
    expected, actual = RECORDED[run], outputs[run]
    assert actual.get("exception") is None, f"rectify {' '.join(actual['args'])} raised {actual['exception']}"
    head = {k: expected[k] for k in ("args", "exit_code", "stdout", "stderr")}
    got = {k: actual[k] for k in head}
    diffs = compare(head, got, f"${run}")
    missing = sorted(set(expected["files"]) - set(actual["files"]))
    extra = sorted(set(actual["files"]) - set(expected["files"]))
    if missing or extra:
        diffs.insert(0, f"${run}.files: missing {missing}, unexpected {extra}")
    _fail_on(diffs, f"rectify {run}")


def _output_cases():
    return [pytest.param(run, path, id=f"{run}:{path}") for run, rec in RECORDED.items() for path in rec["files"]]


@pytest.mark.parametrize("run,path", _output_cases())
def test_output(outputs, run, path):
    """One output file against its recorded summary."""
    _skip_if_optional(run)
    actual = outputs[run]["files"].get(path)
    assert actual is not None, f"rectify {run} no longer writes {path} {HOW_TO}"
    _fail_on(compare(RECORDED[run]["files"][path], actual, f"${path}", STRICT), path)


def test_goldens_are_small():
    """The recorded summaries stay reviewable (well under 1 MB in all)."""
    total = sum(p.stat().st_size for p in GOLDEN_DIR.glob("*.json"))
    assert total < 1_000_000, total
