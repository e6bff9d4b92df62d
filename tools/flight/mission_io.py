"""Read mission files as ground stations write them: QGroundControl ``.plan`` and ``QGC WPL 110``.

Both are turned into :class:`mavwire.mission_items.MissionItem` rows (the fields of a MAVLink
``MISSION_ITEM_INT``, latitude/longitude as degrees × 1e7) grouped by mission type (mission,
fence, rally), ready for the mission upload protocol.

- ``.plan`` (JSON): ``mission.items[]`` SimpleItems (``command``, ``frame``, seven ``params`` with
  ``null`` for NaN), ``geoFence.circles[]`` / ``geoFence.polygons[]`` (``inclusion`` false →
  exclusion: MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION 5004 / POLYGON_VERTEX_EXCLUSION 5002, true → 5003 /
  5001) and ``rallyPoints.points[]`` (MAV_CMD_NAV_RALLY_POINT 5100). ComplexItems (surveys) are
  refused with a clear error: they need QGroundControl's own expansion.
- ``QGC WPL 110`` (text): twelve tab/space separated columns per line,
  ``seq current frame command p1 p2 p3 p4 lat lon alt autocontinue``; ``#`` lines are comments.

Every error names the file and the line or JSON path of the offending field.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

from mavwire.codec import mavlink
from mavwire.mission_items import POSITIONAL_COMMANDS, MissionItem, MissionType, deg_e7

_FRAME_RELATIVE = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT  # QGroundControl's default frame


class MissionFileError(ValueError):
    """A mission file is malformed; the message names the file and the field or line."""


@dataclass(frozen=True, slots=True)
class MissionPlan:
    """Items of a file by mission type, plus the planned home when the file gives one."""

    mission: tuple[MissionItem, ...]
    fence: tuple[MissionItem, ...]
    rally: tuple[MissionItem, ...]
    planned_home: tuple[float, float, float] | None = None

    def by_type(self, mission_type: int) -> tuple[MissionItem, ...]:
        """Items of one MAV_MISSION_TYPE (0 mission, 1 fence, 2 rally)."""
        return {0: self.mission, 1: self.fence, 2: self.rally}[mission_type]


def load_mission_file(path: str | Path) -> MissionPlan:
    """Read a ``.plan`` (JSON) or ``QGC WPL 110`` file, chosen by its content."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise MissionFileError(f"{path}: cannot read mission file: {exc.strerror}") from exc
    if text.lstrip().startswith("{"):
        return _parse_plan(path, text)
    if text.startswith("QGC WPL 110"):
        return _parse_wpl(path, text)
    raise MissionFileError(
        f"{path}: line 1: not a QGroundControl .plan (JSON) nor a 'QGC WPL 110' file"
    )


def _number(path: Path, where: str, value: object) -> float:
    if value is None:
        return math.nan
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise MissionFileError(f"{path}: {where}: expected a number or null, got {value!r}")
    return float(value)


def _check_lat_lon(path: Path, where: str, lat: float, lon: float) -> None:
    if not (-90.0 <= lat <= 90.0) or not (-180.0 <= lon <= 180.0):
        raise MissionFileError(f"{path}: {where}: latitude/longitude out of range ({lat}, {lon})")


def _param_int(value: float) -> int:
    """Param 5 or 6 of a non-positional command as MISSION_ITEM_INT carries it (NaN: 0)."""
    return int(value) if math.isfinite(value) else 0


def _mission_item(
    path: Path,
    where: str,
    seq: int,
    frame: int,
    command: int,
    current: int,
    autocontinue: int,
    p: list[float],
) -> MissionItem:
    """A mission item from the seven QGC parameters (p1..p4, lat/x, lon/y, alt/z), checked."""
    if command in POSITIONAL_COMMANDS:
        _check_lat_lon(path, where, p[4], p[5])
        x, y = deg_e7(p[4]), deg_e7(p[5])
    else:
        x, y = _param_int(p[4]), _param_int(p[5])
    return MissionItem(
        seq=seq, frame=frame, command=command, current=current, autocontinue=autocontinue,
        param1=p[0], param2=p[1], param3=p[2], param4=p[3], x=x, y=y, z=p[6],
        mission_type=MissionType.MISSION,
    )  # fmt: skip


def _parse_plan(path: Path, text: str) -> MissionPlan:
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise MissionFileError(f"{path}: line {exc.lineno}: invalid JSON: {exc.msg}") from exc
    if not isinstance(doc, dict) or doc.get("fileType") != "Plan":
        raise MissionFileError(f'{path}: fileType: expected "Plan"')
    mission = doc.get("mission", {})
    if not isinstance(mission, dict):
        raise MissionFileError(f"{path}: mission: expected an object")
    home = mission.get("plannedHomePosition")
    planned_home = None
    if home is not None:
        if not (isinstance(home, list) and len(home) == 3):
            raise MissionFileError(f"{path}: mission.plannedHomePosition: expected [lat, lon, alt]")
        lat, lon, alt = (_number(path, "mission.plannedHomePosition", v) for v in home)
        _check_lat_lon(path, "mission.plannedHomePosition", lat, lon)
        planned_home = (lat, lon, alt)

    items: list[MissionItem] = []
    for k, raw in enumerate(mission.get("items", [])):
        where = f"mission.items[{k}]"
        if not isinstance(raw, dict):
            raise MissionFileError(f"{path}: {where}: expected an object")
        if raw.get("type") != "SimpleItem":
            raise MissionFileError(
                f"{path}: {where}.type: {raw.get('type')!r} is not supported "
                "(only SimpleItem; expand complex items in QGroundControl first)"
            )
        params = raw.get("params")
        if not (isinstance(params, list) and len(params) == 7):
            raise MissionFileError(f"{path}: {where}.params: expected 7 values")
        p = [_number(path, f"{where}.params[{j}]", v) for j, v in enumerate(params)]
        command = raw.get("command")
        frame = raw.get("frame", _FRAME_RELATIVE)
        if not isinstance(command, int) or not isinstance(frame, int):
            raise MissionFileError(f"{path}: {where}: command and frame must be integers")
        item = _mission_item(
            path, f"{where}.params[4:6]", len(items), frame, command, int(not items),
            int(bool(raw.get("autoContinue", True))), p,
        )  # fmt: skip
        items.append(item)

    fence = _plan_fence(path, doc.get("geoFence", {}))
    rally = _plan_rally(path, doc.get("rallyPoints", {}))
    return MissionPlan(tuple(items), fence, rally, planned_home)


def _point_item(
    seq: int, command: int, mission_type: MissionType, lat: float, lon: float, z: float, p1: float
) -> MissionItem:
    """A fence vertex or circle, or a rally point, at ``lat``/``lon`` (altitude above home)."""
    return MissionItem(
        seq=seq,
        frame=_FRAME_RELATIVE,
        command=command,
        current=0,
        autocontinue=1,
        param1=p1,
        param2=0.0,
        param3=0.0,
        param4=0.0,
        x=deg_e7(lat),
        y=deg_e7(lon),
        z=z,
        mission_type=mission_type,
    )


def _plan_fence(path: Path, fence: object) -> tuple[MissionItem, ...]:
    if not isinstance(fence, dict):
        raise MissionFileError(f"{path}: geoFence: expected an object")
    out: list[MissionItem] = []
    for k, raw in enumerate(fence.get("circles", [])):
        where = f"geoFence.circles[{k}]"
        try:
            centre = raw["circle"]["center"]
            radius = _number(path, f"{where}.circle.radius", raw["circle"]["radius"])
            inclusion = bool(raw["inclusion"])
        except (KeyError, TypeError) as exc:
            raise MissionFileError(f"{path}: {where}: missing field {exc}") from exc
        lat, lon = (_number(path, f"{where}.circle.center", v) for v in centre)
        _check_lat_lon(path, f"{where}.circle.center", lat, lon)
        if not radius > 0:
            raise MissionFileError(f"{path}: {where}.circle.radius: must be > 0, got {radius}")
        command = (
            mavlink.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION
            if inclusion
            else mavlink.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION
        )
        out.append(_point_item(len(out), command, MissionType.FENCE, lat, lon, 0.0, radius))
    for k, raw in enumerate(fence.get("polygons", [])):
        where = f"geoFence.polygons[{k}]"
        vertices = raw.get("polygon") if isinstance(raw, dict) else None
        if not (isinstance(vertices, list) and len(vertices) >= 3):
            raise MissionFileError(f"{path}: {where}.polygon: expected at least 3 vertices")
        inclusion = bool(raw.get("inclusion", True))
        command = (
            mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
            if inclusion
            else mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION
        )
        count = float(len(vertices))
        for j, vertex in enumerate(vertices):
            lat, lon = (_number(path, f"{where}.polygon[{j}]", v) for v in vertex)
            _check_lat_lon(path, f"{where}.polygon[{j}]", lat, lon)
            out.append(_point_item(len(out), command, MissionType.FENCE, lat, lon, 0.0, count))
    return tuple(out)


def _plan_rally(path: Path, rally: object) -> tuple[MissionItem, ...]:
    if not isinstance(rally, dict):
        raise MissionFileError(f"{path}: rallyPoints: expected an object")
    out: list[MissionItem] = []
    for k, point in enumerate(rally.get("points", [])):
        where = f"rallyPoints.points[{k}]"
        if not (isinstance(point, list) and len(point) == 3):
            raise MissionFileError(f"{path}: {where}: expected [lat, lon, alt]")
        lat, lon, alt = (_number(path, where, v) for v in point)
        _check_lat_lon(path, where, lat, lon)
        command = mavlink.MAV_CMD_NAV_RALLY_POINT
        out.append(_point_item(k, command, MissionType.RALLY, lat, lon, alt, 0.0))
    return tuple(out)


def _parse_wpl(path: Path, text: str) -> MissionPlan:
    items: list[MissionItem] = []
    for lineno, line in enumerate(text.splitlines()[1:], start=2):
        stripped = line.strip()
        if not stripped or stripped.startswith("#"):
            continue
        cols = stripped.split()
        if len(cols) != 12:
            raise MissionFileError(f"{path}: line {lineno}: expected 12 columns, got {len(cols)}")
        try:
            seq, current, frame, command = (int(c) for c in cols[:4])
            p = [float(c) for c in cols[4:11]]
            autocontinue = int(cols[11])
        except ValueError as exc:
            raise MissionFileError(f"{path}: line {lineno}: {exc}") from exc
        if seq != len(items):
            raise MissionFileError(
                f"{path}: line {lineno}: sequence number {seq}, expected {len(items)}"
            )
        item = _mission_item(path, f"line {lineno}", seq, frame, command, current, autocontinue, p)
        items.append(item)
    return MissionPlan(tuple(items), (), ())
