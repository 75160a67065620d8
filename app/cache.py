"""The service's caches: region entries kept as bytes (bounded by count and bytes), and small LRUs."""

from __future__ import annotations

import math
import threading
from collections import OrderedDict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Generic, TypeVar

import orjson

from solver.corner_forces import CornerForces

__all__ = ["Lru", "RegionCache", "RegionEntry", "dumps", "signed_margin"]

V = TypeVar("V")

_OPTS = orjson.OPT_SERIALIZE_NUMPY | orjson.OPT_NON_STR_KEYS


def dumps(obj: Any) -> bytes:
    """Compact JSON by orjson; a non-finite float (never expected) becomes null, never invalid JSON.

    Examples
    --------
    >>> dumps({"a": [1, 0.5, float("nan")]})
    b'{"a":[1,0.5,null]}'
    """
    return orjson.dumps(obj, option=_OPTS)


def signed_margin(polygon: Sequence[Sequence[float]], com: Sequence[float]) -> float:
    """Signed distance (m) from ``com`` to the boundary of a convex polygon, positive inside.

    A polygon of one or two points (no interior) gives minus the distance to it.

    Examples
    --------
    >>> signed_margin([[0, 0], [2, 0], [2, 2], [0, 2]], [0.5, 1.0])
    0.5
    >>> signed_margin([[0, 0], [2, 0], [2, 2], [0, 2]], [3.0, 1.0])
    -1.0
    >>> signed_margin([[0, 0], [2, 0]], [1.0, 1.0])
    -1.0
    """
    from shapely.geometry import LineString, Point, Polygon

    p = Point(float(com[0]), float(com[1]))
    pts = [(float(a), float(b)) for a, b in polygon]
    if len(pts) >= 3:
        poly = Polygon(pts)
        d = float(poly.exterior.distance(p))
        return d if poly.covers(p) else -d
    if len(pts) == 2:
        return -float(LineString(pts).distance(p))
    if len(pts) == 1:
        return -float(Point(pts[0]).distance(p))
    raise ValueError("empty polygon")


@dataclass
class RegionEntry:
    """A computed region: its serialised JSON and what equilibrium answers need of it.

    Only bytes are kept (a region's JSON as Python objects takes several times its size);
    :attr:`region` parses them again when a picture is drawn.
    """

    body: bytes
    status: str
    socp: dict[str, Any]  # the SOCP block without vertices and boundary (polygon, bound, clip box)
    hit: bool = False
    svg: str | None = field(default=None, repr=False)
    corners: CornerForces | None = field(default=None, repr=False)  # decides equilibria inside the polygon
    _shape: list[Any] = field(default_factory=list, repr=False)  # shared by the cache's copies

    @classmethod
    def of(cls, d: Mapping[str, Any], corners: CornerForces | None = None) -> RegionEntry:
        """The entry of a region's JSON (and the forces at its SOCP polygon's corners)."""
        socp = {k: v for k, v in (d.get("socp") or {}).items() if k not in ("vertices", "boundary")}
        return cls(dumps(d), str(d["status"]), socp, corners=corners)

    @property
    def region(self) -> dict[str, Any]:
        """The region's JSON object (parsed from :attr:`body`)."""
        out: dict[str, Any] = orjson.loads(self.body)
        return out

    @property
    def nbytes(self) -> int:
        """Approximate memory held: the JSON, the picture, the kept polygon and the corners' forces."""
        poly = self.socp.get("polygon") or []
        corners = 0 if self.corners is None else self.corners.nbytes
        return len(self.body) + len(self.svg or "") + 200 * len(poly) + corners + 1000

    def copy(self, hit: bool) -> RegionEntry:
        """The same entry, marked as a cache hit or miss."""
        return RegionEntry(self.body, self.status, self.socp, hit, self.svg, self.corners, self._shape)

    def margin(self, com: Any) -> float:
        """Signed distance (m) from ``com`` to the SOCP polygon's boundary, positive inside (nan: no polygon)."""
        polygon = self.socp["polygon"]
        if not polygon:  # an unbounded region that misses its clip box
            return math.nan
        if len(polygon) < 3:
            return signed_margin(polygon, com)
        if not self._shape:
            from shapely import prepared
            from shapely.geometry import Polygon

            poly = Polygon(polygon)
            self._shape.append((poly.exterior, prepared.prep(poly)))
        from shapely.geometry import Point

        ring, prep = self._shape[0]
        p = Point(float(com[0]), float(com[1]))
        d = float(ring.distance(p))
        return d if prep.covers(p) else -d


class RegionCache:
    """Least recently used entries, bounded by count and by bytes."""

    def __init__(self, size: int, max_bytes: int) -> None:
        self.size = size
        self.max_bytes = max_bytes
        self.nbytes = 0
        self._d: OrderedDict[Any, tuple[RegionEntry, int]] = OrderedDict()
        self._lock = threading.Lock()

    def get(self, key: Any) -> RegionEntry | None:
        """The entry of ``key`` (now the most recently used), or None."""
        with self._lock:
            item = self._d.get(key)
            if item is None:
                return None
            self._d.move_to_end(key)
            return item[0]

    def put(self, key: Any, entry: RegionEntry) -> None:
        """Insert or re-measure ``entry``; an entry larger than the whole budget is not kept."""
        size = entry.nbytes
        with self._lock:
            old = self._d.pop(key, None)
            if old is not None:
                self.nbytes -= old[1]
            if self.size <= 0 or size > self.max_bytes:
                return
            self._d[key] = (entry, size)
            self.nbytes += size
            while len(self._d) > self.size or self.nbytes > self.max_bytes:
                _, (_, n) = self._d.popitem(last=False)
                self.nbytes -= n

    def __len__(self) -> int:
        return len(self._d)


class Lru(Generic[V]):
    """At most ``size`` values (at least one), least recently used first out; safe across threads.

    Examples
    --------
    >>> kept: Lru[str] = Lru(2)
    >>> kept.put("a", "A"), kept.put("b", "B"), kept.get("a"), kept.put("c", "C")
    ('A', 'B', 'A', 'C')
    >>> kept.get("b"), len(kept)
    (None, 2)
    """

    def __init__(self, size: int) -> None:
        self.size = max(size, 1)
        self._d: OrderedDict[Any, V] = OrderedDict()
        self._lock = threading.Lock()

    def get(self, key: Any) -> V | None:
        """The value of ``key`` (now the most recently used), or None."""
        with self._lock:
            value = self._d.get(key)
            if value is not None:
                self._d.move_to_end(key)
            return value

    def put(self, key: Any, value: V) -> V:
        """Keep ``value`` under ``key`` (evicting the least recently used beyond ``size``); returns it."""
        with self._lock:
            self._d[key] = value
            self._d.move_to_end(key)
            while len(self._d) > self.size:
                self._d.popitem(last=False)
        return value

    def __len__(self) -> int:
        return len(self._d)
