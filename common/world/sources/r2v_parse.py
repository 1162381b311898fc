"""R2V floor-plan files: parsing, and rasterising a plan's walls and doors onto the scene grid.

Format (``../shared/data/README.md``): one item per line, tab-separated ``x1 y1 x2 y2 category
d1 d2`` in source-image pixels (``y`` points down), a trailing tab allowed. ``wall`` and
``door`` items are segments (wall centre lines; a door is an opening on a wall line); room
labels are small boxes inside their room; fixtures are axis-aligned boxes.

Parsing is strict:

* a line needs the 4 coordinates, a known category and ``d1``; ``d2`` may be missing (five
  shipped lines end after ``d1``: two ``stairs``, two ``toilet``, one ``special``). Any other
  field count, a non-numeric coordinate or attribute, or an unknown category is a
  ``"malformed_line"`` naming ``file:line``. Blank lines are skipped.
* ``d1``/``d2`` are annotation attributes (door style, wall kind, junction type); kept, never
  used for geometry.
* ``point`` items (12 plans) are zero-size boxes sitting on wall corners: R2V's wall-junction
  primitives (``d1`` 1-4, apparently the number of arms). They carry no geometry and are
  ignored downstream.

Rasterising (:func:`rasterise_plan`) maps image ``(x, y)`` to world ``(x, y)`` by one scale
``m_per_px`` and a translation that puts the items' bounding box ``margin_m`` + wall thickness
away from the grid border. World ``y`` grows with image rows, so the world frame is the plan
image's frame: a mirror image of a top view (``imshow(origin="lower")`` shows it flipped),
which does not matter for navigation. Walls are drawn ``WorldConfig.wall_thickness`` thick
with :mod:`common.world.raster`, ends extended by half the thickness, which already closes
collinear and T-junction gaps in the annotation of up to one thickness (15 cm). Any other
wall end that stops short of another wall or door segment by at most ``R2VConfig.gap_close_m``
(10 cm, in whatever direction) is joined to the nearest point of that segment by a connector
of wall thickness. The shipped plans have ~1,650 wall ends with 0.1–8 cm gaps against 46,700
that touch exactly; the next mode, 0.3–1 m, is free-standing wall ends and real openings,
left alone (closing up to 25 cm changes the load outcome of 2 of 1,032 plans, one each way).
Doors are drawn as temporary barriers (unextended, wall thickness) for the room regions;
their cells are the door openings.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from common.world.raster import draw_segment, fill_polygon, label_regions, segment_polygon
from common.world.scene import SceneRejected

WALL = "wall"
DOOR = "door"
SEGMENT_CATEGORIES: tuple[str, ...] = (WALL, DOOR)
ROOM_LABELS: tuple[str, ...] = (
    "bedroom", "bathroom", "restroom", "washing_room", "kitchen", "living_room", "corridor",
    "entrance", "closet", "balcony", "stairs",
)
FIXTURES: tuple[str, ...] = (
    "toilet", "bathtub", "washing_basin", "cooking_counter", "special", "PS", "point",
)
CATEGORIES: frozenset[str] = frozenset(SEGMENT_CATEGORIES + ROOM_LABELS + FIXTURES)


@dataclass(frozen=True)
class R2VItem:
    """One line of a plan file: a segment (wall, door) or a box (label, fixture), in px."""

    x1: float
    y1: float
    x2: float
    y2: float
    category: str
    d1: int
    d2: int | None
    line: int

    @property
    def length(self) -> float:
        """Segment length (px)."""
        return math.hypot(self.x2 - self.x1, self.y2 - self.y1)

    @property
    def center(self) -> tuple[float, float]:
        return (self.x1 + self.x2) / 2.0, (self.y1 + self.y2) / 2.0

    @property
    def box_sides(self) -> tuple[float, float]:
        """(long, short) side of the axis-aligned box (px)."""
        w, h = abs(self.x2 - self.x1), abs(self.y2 - self.y1)
        return max(w, h), min(w, h)


@dataclass(frozen=True)
class R2VPlan:
    """A parsed plan file."""

    path: Path
    items: tuple[R2VItem, ...]

    @property
    def name(self) -> str:
        return self.path.stem

    def of(self, *categories: str) -> list[R2VItem]:
        """Items of the given categories, in file order."""
        return [it for it in self.items if it.category in categories]

    @property
    def walls(self) -> list[R2VItem]:
        return self.of(WALL)

    @property
    def doors(self) -> list[R2VItem]:
        return self.of(DOOR)

    @property
    def labels(self) -> list[R2VItem]:
        return self.of(*ROOM_LABELS)

    def bounds(self) -> tuple[float, float, float, float]:
        """(x_min, y_min, x_max, y_max) over every item (px)."""
        xs = [v for it in self.items for v in (it.x1, it.x2)]
        ys = [v for it in self.items for v in (it.y1, it.y2)]
        return min(xs), min(ys), max(xs), max(ys)


def _number(text: str, what: str, where: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise SceneRejected("malformed_line", f"{where}: {what} {text!r} is not a number") from None
    if not math.isfinite(v):
        raise SceneRejected("malformed_line", f"{where}: {what} {text!r} is not finite")
    return v


def _integer(text: str, what: str, where: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise SceneRejected("malformed_line",
                            f"{where}: {what} {text!r} is not an integer") from None


def parse_r2v(path: str | Path) -> R2VPlan:
    """Read a plan file. Raises :class:`SceneRejected` ``"unreadable"`` (missing file, not
    UTF-8), ``"malformed_line"`` (``file:line`` in the detail) or ``"empty_plan"`` (no items
    or no wall)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise SceneRejected("unreadable", f"{path}: {e}") from e
    items: list[R2VItem] = []
    for lineno, raw in enumerate(text.splitlines(), start=1):
        if not raw.strip():
            continue
        fields = raw.rstrip("\r").split("\t")
        if fields[-1] == "":
            fields.pop()  # the trailing tab
        where = f"{path}:{lineno}"
        if len(fields) not in (6, 7):
            raise SceneRejected("malformed_line", f"{where}: expected 7 tab-separated fields "
                                f"'x1 y1 x2 y2 category d1 d2', got {len(fields)}: {raw!r}")
        coords = [_number(fields[i], n, where) for i, n in enumerate(("x1", "y1", "x2", "y2"))]
        cat = fields[4].strip()
        if cat not in CATEGORIES:
            raise SceneRejected("malformed_line", f"{where}: unknown category {cat!r}; expected "
                                f"one of {sorted(CATEGORIES)}")
        d1 = _integer(fields[5], "d1", where)
        d2 = _integer(fields[6], "d2", where) if len(fields) == 7 else None
        items.append(R2VItem(*coords, category=cat, d1=d1, d2=d2, line=lineno))
    if not items:
        raise SceneRejected("empty_plan", f"{path}: no items")
    if not any(it.category == WALL for it in items):
        raise SceneRejected("empty_plan", f"{path}: no wall segments")
    return R2VPlan(path=path, items=tuple(items))


# ---- rasterising ----------------------------------------------------------------------------


@dataclass(frozen=True)
class PlanFrame:
    """The affine map image px → world m: ``world = (px - origin_px) * m_per_px + offset_m``."""

    m_per_px: float
    origin_px: tuple[float, float]
    offset_m: float
    shape: tuple[int, int]
    resolution: float

    def to_world(self, x: float, y: float) -> tuple[float, float]:
        return ((x - self.origin_px[0]) * self.m_per_px + self.offset_m,
                (y - self.origin_px[1]) * self.m_per_px + self.offset_m)

    def to_cell(self, x: float, y: float) -> tuple[int, int]:
        """(row, col) of the cell holding image point (x, y), clamped to the grid."""
        wx, wy = self.to_world(x, y)
        r = min(max(int(wy // self.resolution), 0), self.shape[0] - 1)
        c = min(max(int(wx // self.resolution), 0), self.shape[1] - 1)
        return r, c


@dataclass(frozen=True)
class PlanRaster:
    """Walls, door openings and the regions they enclose, on the scene grid.

    ``walls``: wall cells (connectors included, door openings not yet cut). ``door_cells``:
    cells of each door's opening rectangle (a list, one bool grid per door in ``plan.doors``
    order). ``regions``: 4-connected components of the cells that are neither wall nor door
    (0 = barrier, 1..n-1 = regions); ``outdoor``: region ids touching the grid border;
    ``area_cells``: cells per region id. ``gaps_closed``: wall ends joined by connectors.
    """

    frame: PlanFrame
    walls: np.ndarray
    door_cells: list[np.ndarray]
    regions: np.ndarray
    n_regions: int
    outdoor: frozenset[int]
    area_cells: np.ndarray
    gaps_closed: int


def plan_frame(plan: R2VPlan, m_per_px: float, resolution: float, margin_m: float) -> PlanFrame:
    """The frame placing the plan's bounding box ``margin_m`` from every grid border."""
    x0, y0, x1, y1 = plan.bounds()
    w = math.ceil(((x1 - x0) * m_per_px + 2 * margin_m) / resolution)
    h = math.ceil(((y1 - y0) * m_per_px + 2 * margin_m) / resolution)
    return PlanFrame(m_per_px, (x0, y0), margin_m, (h, w), resolution)


def gap_connectors(plan: R2VPlan, max_gap_px: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """For each wall end lying ``0 < d <= max_gap_px`` from the nearest other wall or door
    segment, the connector (end, nearest point). Ends that touch are left alone."""
    segs = plan.of(WALL, DOOR)
    a = np.array([[it.x1, it.y1] for it in segs])
    b = np.array([[it.x2, it.y2] for it in segs])
    wall_idx = np.array([i for i, it in enumerate(segs) if it.category == WALL])
    ends = np.concatenate([a[wall_idx], b[wall_idx]])  # (m, 2)
    own = np.concatenate([wall_idx, wall_idx])
    ab = b - a  # (n, 2)
    den = np.maximum((ab * ab).sum(1), 1e-12)
    t = np.clip(((ends[:, None, :] - a[None]) * ab[None]).sum(2) / den[None], 0.0, 1.0)
    closest = a[None] + t[..., None] * ab[None]  # (m, n, 2)
    dist = np.hypot(*(closest - ends[:, None, :]).transpose(2, 0, 1))
    dist[np.arange(len(ends)), own] = np.inf
    j = dist.argmin(1)
    d = dist[np.arange(len(ends)), j]
    return [(ends[k], closest[k, j[k]]) for k in np.flatnonzero((d > 1e-9) & (d <= max_gap_px))]


def rasterise_plan(plan: R2VPlan, m_per_px: float, resolution: float, wall_thickness: float,
                   margin_m: float, gap_close_m: float) -> PlanRaster:
    """Walls, door openings and enclosed regions of ``plan`` at scale ``m_per_px``.

    ``margin_m`` is the outdoor band beyond the walls' outer faces (the frame's margin adds the
    wall thickness to it).
    """
    frame = plan_frame(plan, m_per_px, resolution, margin_m + wall_thickness)
    walls = np.zeros(frame.shape, dtype=np.uint8)
    for it in plan.walls:
        draw_segment(walls, frame.to_world(it.x1, it.y1), frame.to_world(it.x2, it.y2),
                     wall_thickness, resolution)
    connectors = gap_connectors(plan, gap_close_m / m_per_px)
    for a, b in connectors:
        draw_segment(walls, frame.to_world(*a), frame.to_world(*b), wall_thickness, resolution)
    barrier = walls.copy()
    door_cells = []
    for it in plan.doors:
        m = np.zeros(frame.shape, dtype=np.uint8)
        poly = segment_polygon(frame.to_world(it.x1, it.y1), frame.to_world(it.x2, it.y2),
                               max(wall_thickness, resolution), extend_m=0.0)
        fill_polygon(m, poly, resolution)
        if not m.any():  # a door shorter than a cell still blocks its centre cell
            r, c = frame.to_cell(*it.center)
            m[r, c] = 1
        door_cells.append(m.astype(bool))
        barrier |= m
    n, regions = label_regions(barrier == 0, connectivity=4)
    border = np.concatenate([regions[0], regions[-1], regions[:, 0], regions[:, -1]])
    outdoor = frozenset(int(v) for v in np.unique(border) if v != 0)
    area = np.bincount(regions.ravel(), minlength=n)
    return PlanRaster(frame, walls.astype(bool), door_cells, regions, n, outdoor, area,
                      len(connectors))


def label_region(raster: PlanRaster, item: R2VItem) -> int:
    """The region a label box marks: the one under its centre, else the region covering most
    of the box's cells; 0 when the box covers barrier cells only."""
    r, c = raster.frame.to_cell(*item.center)
    rid = int(raster.regions[r, c])
    if rid:
        return rid
    r0, c0 = raster.frame.to_cell(min(item.x1, item.x2), min(item.y1, item.y2))
    r1, c1 = raster.frame.to_cell(max(item.x1, item.x2), max(item.y1, item.y2))
    ids = raster.regions[r0 : r1 + 1, c0 : c1 + 1].ravel()
    ids = ids[ids != 0]
    if ids.size == 0:
        return 0
    vals, counts = np.unique(ids, return_counts=True)
    return int(vals[np.argmax(counts)])
