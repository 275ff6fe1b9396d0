"""Settings of the pipeline: frozen dataclasses checked when they are made, enums for choices.

:class:`SolveSettings` says how one photo is judged (scale, graphical error, tolerance,
blunder test); :class:`RasterSettings` how its photo-plane is made and written;
:class:`BatchOptions` how a project is run. Each is validated in ``__post_init__``, so a
bad value stops the run before any file is read, with a message that names the option.

Choices are :class:`enum.StrEnum` members: they compare equal to, format as and serialise
to their text value (``Interpolation.CUBIC == "cubic"``), so reports and project files keep
the strings they always had. A settings object takes either the member or its text.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from dataclasses import dataclass

from rectify.errors import SettingsError
from rectify.paper import oriented, parse_paper
from rectify.specs import Spec
from rectify.tolerance import ToleranceRule, design_gsd_m, graphical_error_m, parse_scale


class Interpolation(enum.StrEnum):
    """How the photo is sampled (rectify.resample.resampler.INTERPOLATIONS)."""

    NEAREST = "nearest"
    LINEAR = "linear"
    CUBIC = "cubic"
    LANCZOS = "lanczos"


class Antialias(enum.StrEnum):
    """Reduce the photo first when the output is much coarser: "auto", "on" or "off"."""

    AUTO = "auto"
    ON = "on"
    OFF = "off"

    @property
    def resampler_value(self):
        """What :class:`rectify.resample.resampler.Resampler` takes: "auto", True or False."""
        return {"auto": "auto", "on": True, "off": False}[self.value]


class OutputFormat(enum.StrEnum):
    """Raster outputs of ``rectify image``: the GeoTIFF and the PNG / JPEG views."""

    TIF = "tif"
    PNG = "png"
    JPG = "jpg"


class Compression(enum.StrEnum):
    """GeoTIFF compression (:data:`rectify.writers.geotiff.COMPRESSIONS`; the README's table)."""

    DEFLATE = "deflate"
    LZW = "lzw"
    ZSTD = "zstd"
    JPEG = "jpeg"
    NONE = "none"


class DxfUnits(enum.StrEnum):
    """Drawing units of the DXF: metres or millimetres."""

    M = "m"
    MM = "mm"


class DxfVersion(enum.StrEnum):
    """DXF release a drawing is written as (:func:`rectify.writers.dxf.write_facade_dxf`)."""

    R2010 = "R2010"
    R2013 = "R2013"
    R2018 = "R2018"


class FixK3(enum.StrEnum):
    """Whether a camera calibration fixes the r^6 term k3 to 0: "auto" (unless it is
    significant), "yes" or "no"."""

    AUTO = "auto"
    YES = "yes"
    NO = "no"

    @property
    def calibration_value(self):
        """What :mod:`rectify.calibration` takes as ``fix_k3``: "auto", True or False."""
        return {"auto": "auto", "yes": True, "no": False}[self.value]


class PointsFrame(enum.StrEnum):
    """Frame of the pixel coordinates in a points file: "display" (as a viewer shows the
    photo, EXIF orientation applied: what a person marking points saw) or "raw" (the stored
    pixel grid, in which the calibration is defined)."""

    DISPLAY = "display"
    RAW = "raw"


class Blend(enum.StrEnum):
    """How the photos of a mosaic are blended at the seams (rectify.mosaic)."""

    FEATHER = "feather"
    MULTIBAND = "multiband"


def choice(enum_cls: type[enum.StrEnum], value, option: str):
    """``value`` as a member of ``enum_cls``; SettingsError naming ``option`` and the choices."""
    try:
        return enum_cls(value)
    except ValueError:
        raise SettingsError(f"{option} {value!r}: use one of {', '.join(m.value for m in enum_cls)}") from None


#: Outputs of ``rectify image`` when --format is not given: the GeoTIFF (lossless, with
#: alpha) for GIS and a JPEG with its world file for CAD. Not PNG by default: on a 40 MP
#: raster PNG encoding takes 2-3 s, more than the whole rest of the run, and JPEG 0.3 s
#: (measured, see bench/); --format png gives a lossless, transparent view.
DEFAULT_FORMATS = (OutputFormat.TIF, OutputFormat.JPG)
VIEW_FORMATS = (OutputFormat.PNG, OutputFormat.JPG)


def _as_text(value):
    """A number as its text (scale 50 -> "50", tolerance 0.012 -> "0.012"), a text as it is."""
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return repr(value)
    return value


def _as_number(value, option: str):
    """A number, or the number a text spells; None stays None."""
    if value is None or isinstance(value, bool) or not isinstance(value, str):
        return value
    try:
        return float(value)
    except ValueError:
        raise SettingsError(f"{option} {value!r}: expected a number") from None


def _positive_length(value, option: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (math.isfinite(value) and value > 0):
        raise SettingsError(f"{option} {value}: the output pixel size must be a positive length in metres")
    return float(value)


@dataclass(frozen=True)
class SolveSettings:
    """Options of a solve, as given on the command line, in a project file or in the app
    (all three make them with :meth:`from_values`).

    scale : "1:N" drawing scale (or the number N), or None (then no graphical-error tolerance)
    graphical_error_mm : drawing error per mm of paper, 0.1-0.2 (E_GR = this x N)
    tolerance : rule text, "egr", "2.5gsd", "12mm", "0.012" (the threshold of the default
        specification; a named ``spec`` states its own)
    spec : the survey specification the verdict is judged by (:class:`rectify.specs.Spec`, or
        its text: "egr", "eckstein-III", "din18710-OGL3", "custom:15mm:rmse")
    gsd_m : ground sample distance the tolerance refers to (default: design GSD = E_GR / 2)
    drop_outliers : exclude control points flagged by data snooping and refit
    alpha : overall significance level of the blunder test

    Raises SettingsError when made with a scale, graphical error, tolerance, GSD or alpha
    that cannot be used, or a specification that is unknown, is not defined at the scale or
    is given with a tolerance rule of its own.
    """

    scale: str | float | None = None
    graphical_error_mm: float = 0.2
    tolerance: str = "egr"
    gsd_m: float | None = None
    drop_outliers: bool = False
    alpha: float = 0.001
    spec: Spec = Spec()

    def __post_init__(self):
        if self.scale is not None:
            parse_scale(self.scale)
        graphical_error_m(1.0, self.graphical_error_mm)
        ToleranceRule.parse(self.tolerance)
        object.__setattr__(self, "spec", Spec.parse(self.spec))  # frozen: the text as its Spec
        if not self.spec.is_default:
            if ToleranceRule.parse(self.tolerance) != ToleranceRule.parse("egr"):
                raise SettingsError(
                    f"--tolerance {self.tolerance} sets the threshold of the graphical-error specification; "
                    f"--spec {self.spec.name} states its own: leave out --tolerance, or give "
                    f"--spec custom:LENGTH:max for a length of your own"
                )
            self.spec.threshold_for(self.denominator())  # an Eckstein stage not defined at the scale
        if self.gsd_m is not None:
            if (
                isinstance(self.gsd_m, bool)
                or not isinstance(self.gsd_m, (int, float))
                or not (math.isfinite(self.gsd_m) and self.gsd_m > 0)
            ):
                raise SettingsError(f"--reference-gsd must be a positive length in metres, got {self.gsd_m}")
        alpha = self.alpha
        if isinstance(alpha, bool) or not isinstance(alpha, (int, float)) or not 0.0 < alpha < 1.0:
            raise SettingsError(f"significance level alpha must be between 0 and 1 (e.g. 0.001), got {alpha}")

    @classmethod
    def from_values(
        cls,
        *,
        scale=None,
        graphical_error_mm=None,
        tolerance=None,
        gsd_m=None,
        drop_outliers=None,
        alpha=None,
        spec=None,
    ) -> SolveSettings:
        """The settings from what a user gave -- on the command line, in a project file or
        in the app -- with None for a value not given (then the default).

        scale : "1:50", "1/50", "50" or the number N; a number is kept as its text
        graphical_error_mm : mm on paper, a number or its text
        tolerance : "egr", "2.5gsd", "12mm", "0.012", or a number in metres (kept as its text)
        gsd_m : metres, a number or its text; alpha : a number or its text
        spec : a specification's text ("eckstein-III", "custom:15mm:rmse", ...) or a Spec

        Numbers given as text are read here; the scale and the tolerance rule are parsed as
        the settings are made, so a bad value raises SettingsError before any file is read.
        """
        given = dict(
            scale=_as_text(scale),
            graphical_error_mm=_as_number(graphical_error_mm, "--graphical-error-mm"),
            tolerance=_as_text(tolerance),
            gsd_m=_as_number(gsd_m, "--reference-gsd"),
            drop_outliers=drop_outliers,
            alpha=_as_number(alpha, "alpha"),
            spec=spec,
        )
        return cls(**{k: v for k, v in given.items() if v is not None})

    def denominator(self) -> float | None:
        return None if self.scale is None else parse_scale(self.scale)

    def egr_m(self) -> float | None:
        den = self.denominator()
        return None if den is None else graphical_error_m(den, self.graphical_error_mm)

    def design_gsd_m(self) -> float | None:
        den = self.denominator()
        return None if den is None else design_gsd_m(den, self.graphical_error_mm)

    def reference_gsd_m(self) -> float | None:
        """The GSD a "k x GSD" tolerance refers to: the given one, else the design GSD."""
        return float(self.gsd_m) if self.gsd_m is not None else self.design_gsd_m()

    def tolerance_rule(self) -> ToleranceRule:
        return ToleranceRule.parse(self.tolerance)

    def tolerance_m(self) -> float | None:
        """The tolerance in metres -- the threshold of the specification -- or None when the
        graphical-error rule needs a scale that was not given."""
        if not self.spec.is_default:
            return self.spec.threshold_for(self.denominator())
        rule = self.tolerance_rule()
        egr, gsd = self.egr_m(), self.reference_gsd_m()
        if (rule.kind == "egr" and egr is None) or (rule.kind == "gsd" and gsd is None):
            return None
        return rule.tolerance_m(egr, gsd)

    def tolerance_text(self) -> str:
        """The tolerance for reports: the rule, e.g. "E_GR = 10.0 mm", or the named specification's
        statistic and threshold, e.g. "Eckstein stage III at 1:50: largest |v| of the check points within 25 mm"."""
        if not self.spec.is_default:
            return self.spec.describe(self.tolerance_m(), self.denominator())
        rule = self.tolerance_rule()
        return (
            rule.describe(self.egr_m(), self.reference_gsd_m()) if self.tolerance_m() is not None else rule.describe()
        )

    def spec_label(self) -> str:
        """What names the threshold in the verdict's sentence: "tolerance E_GR = 10.0 mm" for the
        default, else the specification's label ("Eckstein stage III at 1:50")."""
        return f"tolerance {self.tolerance_text()}" if self.spec.is_default else self.spec.label(self.denominator())

    def for_raster(self, raster: RasterSettings) -> SolveSettings:
        """These settings with ``gsd_m`` the raster's output GSD, so that a "k x GSD"
        tolerance refers to it: ``raster.gsd_m`` or, without it, the design GSD of the scale.

        Raises SettingsError when neither is known.
        """
        gsd = raster.gsd_m if raster.gsd_m is not None else self.design_gsd_m()
        if gsd is None:
            raise SettingsError("give the output pixel size (--gsd METRES) or the drawing scale (--scale 1:N)")
        return dataclasses.replace(self, gsd_m=float(gsd))


@dataclass(frozen=True)
class SheetSettings:
    """The PDF drawing sheet written beside the raster (:func:`rectify.writers.sheet.pdf.write_facade_sheet`).

    paper : "A0".."A4" or "WxHmm"; orientation : "auto", "landscape" or "portrait";
    project : the project's name for the title block. The scale is the report's.
    """

    paper: str = "A3"
    orientation: str = "auto"
    project: str = ""

    def __post_init__(self):
        size = parse_paper(self.paper)
        if self.orientation != "auto":
            oriented(size, self.orientation)  # SettingsError naming the choices


@dataclass(frozen=True)
class RasterSettings:
    """How the rectified raster is made and written.

    gsd_m : output pixel size in metres (None: the design GSD of the scale)
    extent : (X0, Y0, X1, Y1) metres, outer pixel edges (None: what the photo sees, clipped
        to the control and check points plus ``margin``)
    interpolation : :class:`Interpolation` (None: the measured default, cubic)
    antialias : :class:`Antialias` — reduce the photo first when the output is much coarser
    formats : :class:`OutputFormat` values (default tif + jpg), in the order given
    margin : share of the control/check point extent added around the automatic extent
    force : allow outputs larger than the size limit
    dxf : also write the CAD drawing ``<stem>.dxf`` (image underlay, points, residuals,
        frame; units ``dxf_units``; the image referenced by an absolute path with
        ``dxf_absolute_image_path``)
    compress : :class:`Compression` of the GeoTIFF (default deflate: every reader has it)
    cog : write the GeoTIFF as a Cloud-Optimised GeoTIFF with overviews
    sheet : :class:`SheetSettings` of the PDF drawing sheet ``<stem>.pdf`` (at the report's
        drawing scale; none without one), or None for no sheet

    Text values are turned into the enum members; a bad one raises SettingsError.
    The drawing elements are data, not settings: they are passed beside these
    (:func:`rectify.actions.image.rectify_photo` ``elements=``).
    """

    gsd_m: float | None = None
    extent: tuple[float, float, float, float] | None = None
    interpolation: Interpolation | None = None
    antialias: Antialias = Antialias.AUTO
    formats: tuple[OutputFormat, ...] = DEFAULT_FORMATS
    margin: float = 0.05
    force: bool = False
    dxf: bool = True
    dxf_units: DxfUnits = DxfUnits.M
    dxf_absolute_image_path: bool = False
    compress: Compression = Compression.DEFLATE
    cog: bool = False
    sheet: SheetSettings | None = None

    def __post_init__(self):
        put = lambda name, value: object.__setattr__(self, name, value)  # noqa: E731  (frozen)
        formats = tuple(self.formats)
        unknown = sorted(str(f) for f in formats if f not in set(OutputFormat))
        if unknown or not formats:
            raise SettingsError(f"output format {', '.join(unknown) or '(none)'}: choose from tif, png, jpg")
        put("formats", tuple(OutputFormat(f) for f in formats))
        put("antialias", choice(Antialias, self.antialias, "--antialias"))
        put("dxf_units", choice(DxfUnits, self.dxf_units, "--dxf-units"))
        put("compress", choice(Compression, self.compress, "--compress"))
        if self.interpolation is not None:
            put("interpolation", choice(Interpolation, self.interpolation, "--interp"))
        if self.gsd_m is not None:
            put("gsd_m", _positive_length(self.gsd_m, "--gsd"))
        if self.extent is not None:
            put("extent", _extent(self.extent))
        if (
            isinstance(self.margin, bool)
            or not isinstance(self.margin, (int, float))
            or not (math.isfinite(self.margin) and self.margin >= 0)
        ):
            raise SettingsError(f"margin {self.margin!r}: must be a number >= 0 (a share of the extent)")

    @property
    def views(self) -> tuple[OutputFormat, ...]:
        """The PNG / JPEG views asked for, PNG first."""
        return tuple(f for f in VIEW_FORMATS if f in self.formats)


def _extent(extent) -> tuple[float, float, float, float]:
    """Four numbers (whether they make a grid is :meth:`rectify.grid.OutputGrid.from_extent`'s check)."""
    try:
        x0, y0, x1, y1 = (float(v) for v in extent)
    except (TypeError, ValueError):
        raise SettingsError(f"extent {extent!r}: expected four numbers X0,Y0,X1,Y1 in metres") from None
    return (x0, y0, x1, y1)


@dataclass(frozen=True)
class BatchOptions:
    """How :func:`rectify.batch.runner.run_project` runs the facades.

    jobs : worker processes (None: all cores; 1 runs in this process)
    scheduler : a Dask scheduler address ("tcp://host:8786") or a dask.distributed Client
        (None: local processes); not together with ``jobs``
    force : redo facades that are up to date
    """

    jobs: int | None = None
    scheduler: object | None = None
    force: bool = False

    def __post_init__(self):
        jobs = self.jobs
        if jobs is not None and (isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1):
            raise SettingsError(f"--jobs {jobs!r}: give a whole number of processes, at least 1")


# ---------------------------------------------------------------------------- surfaces
class SurfaceKind(enum.StrEnum):
    """What the facade is (``--surface``): one plane, or a developable surface fitted to E, N, H."""

    PLANE = "plane"
    CYLINDER = "cylinder"
    CONE = "cone"


class AxisMode(enum.StrEnum):
    """The axis of a cylinder or cone (``--axis``): fitted when its tilt is significant
    ("auto"), held vertical, or always fitted ("free")."""

    AUTO = "auto"
    VERTICAL = "vertical"
    FREE = "free"


@dataclass(frozen=True)
class SurfaceSettings:
    """How a facade that is not one plane is modelled.

    kind : :class:`SurfaceKind`; axis : :class:`AxisMode` (cylinder, cone)
    zero : the development's zero line: a control point id, or an azimuth in degrees
        (clockwise from north) as a number or its text; None: azimuth 0
    max_incidence_deg : developed only where the view ray meets the surface at less than
        this angle from its normal (degrees, in (0, 90))
    """

    kind: SurfaceKind = SurfaceKind.PLANE
    axis: AxisMode = AxisMode.AUTO
    zero: str | float | None = None
    max_incidence_deg: float = 75.0

    def __post_init__(self):
        object.__setattr__(self, "kind", choice(SurfaceKind, self.kind, "--surface"))
        object.__setattr__(self, "axis", choice(AxisMode, self.axis, "--axis"))
        m = self.max_incidence_deg
        if isinstance(m, bool) or not isinstance(m, (int, float)) or not (0.0 < m < 90.0):
            raise SettingsError(f"--max-incidence {m!r}: give an angle in degrees between 0 and 90")
        object.__setattr__(self, "max_incidence_deg", float(m))
        if isinstance(self.zero, bool) or (self.zero is not None and not isinstance(self.zero, (str, int, float))):
            raise SettingsError(f"--zero {self.zero!r}: give a control point id or an azimuth in degrees")

    @property
    def developable(self) -> bool:
        return self.kind in (SurfaceKind.CYLINDER, SurfaceKind.CONE)

    def zero_azimuth_deg(self, ids) -> float | None:
        """The zero line's azimuth (degrees) when ``zero`` is one (or not given: 0); None when
        it names one of ``ids``. SettingsError for a text that is neither."""
        if self.zero is None:
            return 0.0
        if isinstance(self.zero, str) and self.zero in set(ids):
            return None
        try:
            value = float(self.zero)
        except ValueError:
            raise SettingsError(
                f"--zero {self.zero!r}: not a control point id nor an azimuth in degrees; "
                "name a control point of the points file or give degrees clockwise from north"
            ) from None
        if not math.isfinite(value):
            raise SettingsError(f"--zero {self.zero!r}: the azimuth must be a finite number of degrees")
        return value


# ---------------------------------------------------------------------------- rectify ortho


@dataclass(frozen=True)
class RegisterSettings:
    """How a later photo is registered to a plan and compared with it (``rectify register``,
    ``rectify change``).

    alpha : overall significance of the ties' blunder test (Bonferroni over the ties)
    min_area_m2 : smallest change region kept, square metres (None: 64 plan pixels)
    k_mad : the change threshold in robust standard deviations (1.4826 MAD) of the difference
        above its median
    """

    alpha: float = 0.001
    min_area_m2: float | None = None
    k_mad: float = 6.0

    def __post_init__(self):
        alpha = _as_number(self.alpha, "--alpha")
        if not 0.0 < alpha < 1.0:
            raise SettingsError(f"--alpha {self.alpha!r}: must be between 0 and 1 (e.g. 0.001)")
        k = _as_number(self.k_mad, "--k-mad")
        if not (math.isfinite(k) and k > 0):
            raise SettingsError(f"--k-mad {self.k_mad!r}: must be a positive number")
        object.__setattr__(self, "alpha", alpha)
        object.__setattr__(self, "k_mad", k)
        if self.min_area_m2 is not None:
            a = _as_number(self.min_area_m2, "--min-area")
            if not (math.isfinite(a) and a >= 0):
                raise SettingsError(f"--min-area {self.min_area_m2!r}: must be an area >= 0 in square metres")
            object.__setattr__(self, "min_area_m2", a)
