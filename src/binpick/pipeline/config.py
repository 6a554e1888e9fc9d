"""Pipeline configuration: a TOML file with documented defaults; every option is also a CLI flag."""

from __future__ import annotations

import dataclasses
import functools
import tomllib
import typing
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Literal

from binpick.errors import InputError

__all__ = [
    "AttitudeConfig",
    "Config",
    "GraspConfig",
    "PhotometricConfig",
    "RobotConfig",
    "SegmentConfig",
    "StereoConfig",
    "choices",
    "load_config",
    "option_doc",
]

PhotometricMode = Literal["brightness", "albedo_free"]
StereoMatcher = Literal["semiglobal", "fast", "full"]
GraspStrategy = Literal["auto", "simple", "ring2d", "ring3d", "antipodal"]
SurfaceFit = Literal["auto", "on", "off"]
LengthUnit = Literal["mm", "cm", "m", "inch"]


def doc(*text: str) -> dict[str, str]:
    """A configuration field's metadata: its documentation (``--help`` and ``binpick config --print`` show it)."""
    return {"doc": "".join(text)}


def option_doc(f: dataclasses.Field) -> str:
    """The documentation of a configuration field, ``""`` when it has none."""
    return str(f.metadata.get("doc", ""))


@functools.cache
def choices(cls: type, name: str) -> tuple[str, ...] | None:
    """The allowed values of a ``Literal`` field of a configuration dataclass, or None for a free field."""
    t = typing.get_type_hints(cls)[name]
    return typing.get_args(t) if typing.get_origin(t) is Literal else None


def _check_choices(obj: Any, section: str) -> None:
    for f in fields(obj):
        allowed = choices(type(obj), f.name)
        value = getattr(obj, f.name)
        if allowed is not None and value not in allowed:
            msg = f"{section}.{f.name} must be one of {', '.join(allowed)}; got {value!r}"
            raise InputError(msg)


@dataclass(frozen=True)
class PhotometricConfig:
    """Photometric stereo (sec. 2.1)."""

    mode: PhotometricMode = field(
        default="albedo_free",
        metadata=doc(
            "Lookup-table index: 'brightness' (the paper's table on raw triples) or 'albedo_free' (normalised "
            "triples; parts may differ in albedo from the calibration object)."
        ),
    )
    refine: bool = field(
        default=True,
        metadata=doc("Run the detailed pass over the target region with a finer table (sec. 2.4 step 5)."),
    )
    near_lights: bool = field(
        default=True,
        metadata=doc(
            "Fit the lamps as near point lights when the calibration images show the sphere at two or more "
            "places, and correct each pixel for their direction and fall-off; off takes the lights as distant."
        ),
    )
    stereo_heights: bool = field(
        default=True,
        metadata=doc(
            "Under near lights, correct each pixel of the detailed pass for the lamps at the height stereo "
            "measures there, not at the calibration spheres' height."
        ),
    )

    def __post_init__(self) -> None:
        _check_choices(self, "photometric")


@dataclass(frozen=True)
class StereoConfig:
    """PRISM stereo (sec. 2.2)."""

    min_disparity: int | None = field(
        default=None,
        metadata=doc("Smallest disparity searched, px; None takes it from the height table's calibrated range."),
    )
    max_disparity: int | None = field(
        default=None,
        metadata=doc("Largest disparity searched, px; None takes it from the height table."),
    )
    rounds: int | None = field(
        default=None,
        metadata=doc(
            "Most rounds of the warped match that grow matches into surfaces slanted in depth; 1 matches the "
            "warped pair once; None: ``binpick.prism.match``'s default (5, or 2 when the bin is the backdrop)."
        ),
    )
    guide_rounds: int | None = field(
        default=None,
        metadata=doc(
            "Most rounds of the same on the middle scale, before it guides the finest; 0: none; None: "
            "``binpick.prism.match``'s default (8, or 0 when the bin is the backdrop)."
        ),
    )
    grid_step: float = field(
        default=2.0,
        metadata=doc("Spacing of the elevation map's world XY grid, mm."),
    )
    matcher: StereoMatcher = field(
        default="semiglobal",
        metadata=doc(
            "'semiglobal': binpick.prism.match, ∇²G sign costs aggregated semi-globally, coarse guiding fine, the "
            "bin's pixels settled on it; 'fast': the same with preset='fast', a scale coarser and no gradient "
            "refinement; 'full': binpick.prism.match(method='rounds') (rounds, hole search, fall-back, "
            "bring-forward), the pipeline's matcher before the semi-global one ('binpick bench stereo' measures "
            "them; rounds and guide_rounds apply to 'full' alone)."
        ),
    )
    bin_backdrop: bool = field(
        default=True,
        metadata=doc(
            "Match with the bin's disparity as what nothing lies behind, when the bundle knows the bin "
            "(``meta['bin']``) and the right camera (``binpick.prism.bin_disparity``): the pixels on the bin's "
            "floor, walls and rim are matched first on the right image warped by it, the rounds are left the "
            "parts, and the floor beside a part falls back to the bin where the intensities say it lies on it; a "
            "bundle without the bin is matched without it."
        ),
    )

    def __post_init__(self) -> None:
        _check_choices(self, "stereo")
        if self.rounds is not None and self.rounds < 1:
            msg = f"stereo.rounds must be at least 1, got {self.rounds}"
            raise InputError(msg)
        if self.guide_rounds is not None and self.guide_rounds < 0:
            msg = f"stereo.guide_rounds must be at least 0, got {self.guide_rounds}"
            raise InputError(msg)
        if not self.grid_step > 0:
            msg = f"stereo.grid_step must be positive, got {self.grid_step} mm"
            raise InputError(msg)


@dataclass(frozen=True)
class SegmentConfig:
    """Segmentation and target choice (sec. 2.4 steps 3-4)."""

    max_turn_deg: float = field(
        default=30.0,
        metadata=doc("A boundary where the normal turns more than this between neighbouring pixels, degrees."),
    )
    seam_turn_deg: float = field(
        default=45.0,
        metadata=doc(
            "Where the needle map is completed by stereo, the largest turn of the normal between a photometric "
            "pixel and a stereo one within one region, degrees (two sensors' normals differ by both errors)."
        ),
    )
    min_area: int = field(
        default=50,
        metadata=doc("Smallest region kept, pixels."),
    )
    floor_height: float = field(
        default=4.0,
        metadata=doc("Pixels that stereo puts lower than this above the bin floor are background, mm."),
    )
    max_height_step: float = field(
        default=4.0,
        metadata=doc("A boundary where the stereo height jumps more than this between neighbouring pixels, mm."),
    )
    max_targets: int = field(
        default=4,
        metadata=doc(
            "Target regions tried in turn when the first has no collision-free grasp (1: the paper's one target)."
        ),
    )
    min_score: float = field(
        default=0.8,
        metadata=doc("A target whose EGI matches the part's prototypes worse than this is not taken for the part."),
    )
    fallback_area: float = field(
        default=0.1,
        metadata=doc(
            "After the regions with the part's Euler number, try others at least this share of a part's largest "
            "image area (a doughnut whose hole is covered has Euler number 1)."
        ),
    )
    stereo_normals: bool = field(
        default=True,
        metadata=doc(
            "When the needle map yields no pickable target, complete it with normals of the stereo surface where "
            "photometric stereo has none (shadows: a part along a bin wall is in the wall's shadow under one "
            "light) and try again."
        ),
    )


@dataclass(frozen=True)
class GraspConfig:
    """Grasp planning (secs. 3-4)."""

    strategy: GraspStrategy = field(
        default="auto",
        metadata=doc("'simple', 'ring2d', 'ring3d', 'antipodal', or 'auto' (ring3d for a torus, antipodal otherwise)."),
    )
    finger_width: float = field(
        default=10.0,
        metadata=doc("Finger breadth across the closing direction and the approach, mm."),
    )
    finger_thickness: float = field(
        default=6.0,
        metadata=doc("Finger thickness along the closing direction, mm."),
    )
    finger_length: float = field(
        default=40.0,
        metadata=doc("How far the fingers reach past the hand along the approach, mm."),
    )
    min_opening: float = field(
        default=2.0,
        metadata=doc("Narrowest grasp, mm."),
    )
    max_opening: float = field(
        default=50.0,
        metadata=doc("Widest the jaws open, mm."),
    )
    clearance_margin: float = field(
        default=4.0,
        metadata=doc(
            "Gap between each finger and its contact during the approach, mm. Stereo blurs a part's edge over a "
            "millimetre or two; fingers that come down closer would collide with the blur."
        ),
    )
    friction: float = field(
        default=0.0,
        metadata=doc("Coefficient of friction at the contacts; 0 demands exactly collinear normals (sec. 3.1)."),
    )
    min_clearance: float = field(
        default=6.0,
        metadata=doc(
            "A target whose best grasp has less finger clearance than this, mm, is kept aside while the next "
            "target regions are tried (up to segment.max_targets); the grasp with the most clearance is taken. "
            "0 takes the first target with a grasp."
        ),
    )

    def __post_init__(self) -> None:
        _check_choices(self, "grasp")
        if not 0 < self.min_opening < self.max_opening:
            msg = (
                f"grasp openings must satisfy 0 < min_opening < max_opening, got {self.min_opening}, {self.max_opening}"
            )
            raise InputError(msg)
        if self.friction < 0:
            msg = f"grasp.friction must be >= 0, got {self.friction}"
            raise InputError(msg)
        if not self.min_clearance >= 0:
            msg = f"grasp.min_clearance must be >= 0 mm, got {self.min_clearance}"
            raise InputError(msg)


RobotFrame = Literal["base", "world", "camera"]
PoseFormatName = Literal["matrix", "quaternion", "rotvec", "euler-zyx"]


@dataclass(frozen=True)
class RobotConfig:
    """The grasp as the robot takes it: its frame, pose format, tool centre point and approach offsets."""

    frame: RobotFrame = field(
        default="base",
        metadata=doc(
            "Frame of the grasp's 'pose': 'base' (the robot's, from 'binpick calibrate hand-eye'; the world "
            "when the bundle has no hand-eye calibration), 'world' (bin floor z = 0) or 'camera' (photometric)."
        ),
    )
    pose_format: PoseFormatName = field(
        default="matrix",
        metadata=doc("Form of the grasp's 'pose': 'matrix' (4x4 mm), 'quaternion' (xyzw), 'rotvec' or 'euler-zyx'."),
    )
    tcp_offset_mm: float = field(
        default=0.0,
        metadata=doc("The tool centre point's distance from the flange along tool z; the flange pose is given too."),
    )
    pre_grasp_mm: float = field(
        default=100.0,
        metadata=doc("The pre-grasp pose backs off this far from the grasp along the approach, mm."),
    )
    retreat_mm: float = field(
        default=150.0,
        metadata=doc("The retreat pose backs off this far from the grasp along the approach, mm."),
    )

    def __post_init__(self) -> None:
        _check_choices(self, "robot")
        if self.pre_grasp_mm < 0 or self.retreat_mm < 0:
            msg = f"robot.pre_grasp_mm and robot.retreat_mm must be >= 0, got {self.pre_grasp_mm}, {self.retreat_mm}"
            raise InputError(msg)


@dataclass(frozen=True)
class AttitudeConfig:
    """Attitude beyond the EGI match: the stereo surface settles it (issue 35)."""

    surface_fit: SurfaceFit = field(
        default="auto",
        metadata=doc(
            "Grow the target over its part's faces and settle the EGI's attitude hypotheses (and, with several "
            "models, the part's class) by ICP of the mesh on the stereo surface: on, off, or auto (on for every "
            "part but the torus and the sphere, and for a mix of models)."
        ),
    )
    face_settle: bool = field(
        default=True,
        metadata=doc(
            "Where the target region is one flat face of the fitted part (a nut or a gear face up), settle the "
            "surface fit's pose on it: the face's tilt from the region's photometric normals, its turn about its "
            "normal from its outline. Stereo points on a plane cannot fix that turn."
        ),
    )
    max_step: float = field(
        default=4.0,
        metadata=doc("Largest height step (mm) across the boundary of two regions of the same part."),
    )
    fallback_fit_cost: float = field(
        default=5.0,
        metadata=doc(
            "When above 0, a fallback target (a region of another Euler number than the part's, see "
            "segment.fallback_area) is settled by the surface fit even where surface_fit is off, and taken when "
            "the fit costs at most this (mm²) though its EGI match scores under segment.min_score: a part partly "
            "hidden or in shadow shows too little of itself for its EGI. A part without a fixed Euler number (a "
            "mesh part) has no fallback targets; with the surface fit on, its fit decides in the same way. 0: off."
        ),
    )

    def __post_init__(self) -> None:
        _check_choices(self, "attitude")
        if not self.fallback_fit_cost >= 0:
            msg = f"attitude.fallback_fit_cost must be >= 0 mm² (0: off), got {self.fallback_fit_cost}"
            raise InputError(msg)


@dataclass(frozen=True)
class Config:
    """Everything :func:`binpick.pipeline.run` can be told."""

    model: str = field(
        default="auto",
        metadata=doc(
            "The part: 'torus', 'cylinder', 'box', a catalogue part ('bracket', 'nut', ...), a mesh path, a comma "
            "list of them (a mixed bin: each target's class is recognised), or 'auto' (the bundle's parts, else torus)."
        ),
    )
    units: LengthUnit = field(
        default="mm",
        metadata=doc("Length unit of a part file named in model (a bundle's parts carry their own)."),
    )
    concurrent: bool = field(
        default=False,
        metadata=doc(
            "Run the photometric and stereo branches at the same time, as the paper's two Lisp machines did. "
            "Off by default: the lookup table's needle map takes a few ms, and a warm pick in two threads took "
            "0.235 s against 0.223 s in one ('binpick bench pipeline', 640 x 480)."
        ),
    )
    photometric: PhotometricConfig = field(default_factory=PhotometricConfig)
    stereo: StereoConfig = field(default_factory=StereoConfig)
    segment: SegmentConfig = field(default_factory=SegmentConfig)
    grasp: GraspConfig = field(default_factory=GraspConfig)
    robot: RobotConfig = field(default_factory=RobotConfig)
    attitude: AttitudeConfig = field(default_factory=AttitudeConfig)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def replace(self, **dotted: Any) -> Config:
        """A copy with options changed by dotted name: ``cfg.replace(**{"grasp.strategy": "simple"})``."""
        d = self.to_dict()
        for key, value in dotted.items():
            node = d
            *path, leaf = key.split(".")
            for p in path:
                if p not in node or not isinstance(node[p], dict):
                    msg = f"unknown option {key!r}; see 'binpick config --print'"
                    raise InputError(msg)
                node = node[p]
            if leaf not in node:
                msg = f"unknown option {key!r}; see 'binpick config --print'"
                raise InputError(msg)
            node[leaf] = value
        return _from_dict(d, "config")

    def to_toml(self) -> str:
        """The configuration as TOML, each option with its documentation as a comment."""
        out = [
            "# binpick pipeline configuration (binpick config --print). Every option is also a flag of",
            "# 'binpick run' and 'binpick demo': --section.option VALUE, e.g. --grasp.strategy simple.",
            "",
        ]
        out += _toml_section(self, "")
        return "\n".join(out) + "\n"


def _toml_value(v: Any) -> str:
    import tomli_w

    return tomli_w.dumps({"x": v}).split("=", 1)[1].strip()


def _toml_section(obj: Any, name: str) -> list[str]:
    scalars, subs = [], []
    for f in fields(obj):
        v = getattr(obj, f.name)
        if dataclasses.is_dataclass(v):
            subs.append((f.name, v))
            continue
        doc = option_doc(f)
        if doc:
            scalars.append(f"# {doc}")
        scalars.append(f"{f.name} = {_toml_value(v)}" if v is not None else f"# {f.name} = (unset: automatic)")
    lines = ([f"[{name}]"] if name else []) + scalars + [""]
    for sub_name, sub in subs:
        lines += _toml_section(sub, f"{name}.{sub_name}" if name else sub_name)
    return lines


def _from_dict(d: dict, where: str, cls: type = Config) -> Any:
    kw = {}
    known = {f.name: f for f in fields(cls)}
    for k, v in d.items():
        if k not in known:
            msg = f"{where}: unknown option {k!r}; known: {', '.join(known)}"
            raise InputError(msg)
        sub = known[k].default_factory if known[k].default_factory is not dataclasses.MISSING else None
        if sub is not None and dataclasses.is_dataclass(sub):
            if not isinstance(v, dict):
                msg = f"{where}: {k} must be a table of options"
                raise InputError(msg)
            kw[k] = _from_dict(v, f"{where} [{k}]", sub)
        else:
            kw[k] = v
    return cls(**kw)


def load_config(path: str | Path | None) -> Config:
    """Read a TOML configuration; missing options keep their defaults. ``None`` gives the defaults.

    Raises
    ------
    InputError
        The file is missing, is not TOML, or names an unknown option.
    """
    if path is None:
        return Config()
    p = Path(path)
    if not p.is_file():
        msg = f"config file {p} does not exist; write one with 'binpick config --print > {p.name}'"
        raise InputError(msg)
    try:
        d = tomllib.loads(p.read_text())
    except tomllib.TOMLDecodeError as e:
        msg = f"{p} is not valid TOML: {e}"
        raise InputError(msg) from e
    return _from_dict(d, str(p))
