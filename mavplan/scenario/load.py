"""Scenario files: YAML in, a validated, frozen `Scenario` out.

Every input check is made here, by the table of mavplan.scenario.limits
(one row per key) and the generic reader of mavplan.scenario.validate.
The model's keys are described in docs/model.md; README.md ("Scenario
files") lists every key with its default, including the `mission:` section
(how the plan becomes MAVLink items, docs/formats.md).  Errors are raised as
`ScenarioError` with one line naming the file and the key:
``missions/x.yaml: towers[2].range_m must be > 0, got -5``.

Points are ``{east_m, north_m}`` or ``{lat, lon}``; geodetic points are
converted to the local frame here, so the rest of mavplan sees metres only.
"""

from __future__ import annotations

import math
import os
from dataclasses import MISSING, fields
from typing import Any

import yaml

from ..common.errors import FileError, ScenarioError
from ..common.textfile import quote_untrusted, read_text_limited
from .geo import LocalFrame
from .limits import LIMITS, MAX_FILE_BYTES, MAX_OFFSET_M, MAX_STEPS, MAX_TOWERS
from .types import Guidance, MissionOptions, Navigation, Planner, Scenario, Tower, VehicleSpec, Wind
from .validate import Section, kind_of
from .vehicle_params import OVERRIDABLE_KEYS


def load_scenario(path: str | os.PathLike) -> Scenario:
    """Read and validate a scenario file."""
    path = os.fspath(path)
    return scenario_from_dict(load_scenario_data(path), source=path)


def load_scenario_data(path: str | os.PathLike) -> Any:
    """A scenario file's YAML, parsed but not validated (`scenario_from_dict` validates it)."""
    path = os.fspath(path)
    text = read_text_limited(path, MAX_FILE_BYTES, bad=ScenarioError, unreadable=FileError, what="scenario")
    return parse_scenario_yaml(text, source=path)


def parse_scenario(text: str, source: str = "<scenario>") -> Scenario:
    """Validate scenario YAML text; `source` names it in error messages."""
    return scenario_from_dict(parse_scenario_yaml(text, source), source=source)


def parse_scenario_yaml(text: str, source: str = "<scenario>") -> Any:
    """Scenario YAML text -> its data (a key given twice is an error); `source` names it in error messages."""
    try:
        data = yaml.load(text, Loader=_UniqueKeyLoader)  # noqa: S506 (a SafeLoader)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f":{mark.line + 1}" if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ScenarioError(f"{source}{where}: invalid YAML: {problem}") from None
    except RecursionError:
        raise ScenarioError(f"{source}: invalid YAML: nested too deeply") from None
    return data


class _UniqueKeyLoader(yaml.SafeLoader):
    """yaml.SafeLoader that rejects a key given twice in one mapping (PyYAML keeps the last silently)."""

    def construct_mapping(self, node, deep=False):
        if isinstance(node, yaml.MappingNode):
            seen = set()
            for key_node, _ in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge":
                    continue
                key = self.construct_object(key_node, deep=True)
                try:
                    duplicate = key in seen
                    seen.add(key)
                except TypeError:  # unhashable key: the base class reports it
                    continue
                if duplicate:
                    raise yaml.constructor.ConstructorError(
                        None, None, f"duplicate key {quote_untrusted(key, 40)}", key_node.start_mark
                    )
        return super().construct_mapping(node, deep=deep)


def _defaults(cls) -> dict[str, Any]:
    """{field: default} of a section's dataclass: the defaults of its keys."""
    return {f.name: f.default for f in fields(cls) if f.default is not MISSING}


def _read(top: Section, name: str, defaults: dict[str, Any], optional: bool = False) -> dict[str, Any]:
    """Section `name` of the file, read by its rows of LIMITS (and nothing else)."""
    section = top.section(name, optional=optional)
    values = section.read_keys(LIMITS[name], defaults)
    section.finish()
    return values


def scenario_from_dict(data: Any, source: str = "<scenario>") -> Scenario:
    """Validate a scenario already parsed from YAML (a mapping); `source` names it in error messages."""
    top = Section(data, source, "")
    name = top.string("name", default=os.path.splitext(os.path.basename(source))[0] or "scenario")

    o = _read(top, "origin", {"alt_m": 0.0})
    origin = LocalFrame(lat_deg=o["lat"], lon_deg=o["lon"], alt_m=o["alt_m"])

    s = top.section("start")
    start_e, start_n = _point(s, origin)
    start_heading = s.read_keys(LIMITS["start"], {"heading_deg": None})["heading_deg"]
    s.finish()

    g = top.section("goal")
    goal_e, goal_n = _point(g, origin)
    goal_radius = g.read_keys(LIMITS["goal"], {"radius_m": 150.0})["radius_m"]
    g.finish()

    vehicle = VehicleSpec(**_read(top, "vehicle", _defaults(VehicleSpec)))
    navigation = Navigation(**_read(top, "navigation", _defaults(Navigation), optional=True))
    if navigation.fix_interval_s is not None and navigation.fix_interval_s < navigation.dt_s:
        raise ScenarioError(
            f"{source}: navigation.fix_interval_s must be >= navigation.dt_s "
            f"({navigation.dt_s:g}), got {navigation.fix_interval_s:g}"
        )
    if navigation.autopilot_velocity_noise_mps_per_sqrt_s > 0.0 and navigation.fixes != "gps_input":
        raise ScenarioError(
            f"{source}: navigation.autopilot_velocity_noise_mps_per_sqrt_s is the gain of an autopilot fed "
            f"position fixes: it needs navigation.fixes: gps_input, got {navigation.fixes}"
        )
    if navigation.autopilot_gap_sigma_m is not None and navigation.autopilot_velocity_noise_mps_per_sqrt_s <= 0.0:
        raise ScenarioError(
            f"{source}: navigation.autopilot_gap_sigma_m holds the autopilot's own belief in a gap: it needs "
            f"navigation.autopilot_velocity_noise_mps_per_sqrt_s > 0 (the belief), got "
            f"{navigation.autopilot_velocity_noise_mps_per_sqrt_s:g}"
        )

    towers = _towers(top, origin, source)

    r_min = vehicle.min_turn_radius_m
    guidance_defaults = {**_defaults(Guidance), "carrot_distance_m": 2.0 * r_min, "heading_gain_per_s": 1.0,
                         "switch_radius_m": r_min}
    guidance = Guidance(**_read(top, "guidance", guidance_defaults, optional=True))
    wind = _wind(top, vehicle, source)
    planner = Planner(**_read(top, "planner", _defaults(Planner), optional=True))
    mission = MissionOptions(**_read(top, "mission", _defaults(MissionOptions), optional=True))
    override_vehicle = _override_vehicle(top, source)
    top.finish()

    if start_heading is None:
        start_heading = math.degrees(math.atan2(goal_e - start_e, goal_n - start_n)) % 360.0
    scenario = Scenario(
        name=name,
        origin=origin,
        start_east_m=start_e,
        start_north_m=start_n,
        start_heading_deg=start_heading % 360.0,
        goal_east_m=goal_e,
        goal_north_m=goal_n,
        goal_radius_m=goal_radius,
        vehicle=vehicle,
        navigation=navigation,
        towers=towers,
        guidance=guidance,
        planner=planner,
        mission=mission,
        source=source,
        wind=wind,
        override_vehicle=override_vehicle,
    )
    _check_steps(scenario)
    if scenario.straight_line_m <= goal_radius:
        raise ScenarioError(f"{source}: goal must lie outside goal.radius_m of start (start is inside the goal ball)")
    return scenario


def _point(section: Section, origin: LocalFrame) -> tuple[float, float]:
    """Read ``east_m, north_m`` or ``lat, lon`` (not both) of `section` -> local metres."""
    metric = section.has("east_m") or section.has("north_m")
    geodetic = section.has("lat") or section.has("lon")
    where = section.prefix or "point"
    section.used.update(("east_m", "north_m", "lat", "lon"))
    if metric and geodetic:
        raise ScenarioError(f"{section.source}: {where} gives both east_m/north_m and lat/lon; give one pair")
    if geodetic:
        ll = section.read_keys(LIMITS["geodetic"], {})
        east, north = origin.en_from_latlon(ll["lat"], ll["lon"])
        if math.hypot(east, north) > MAX_OFFSET_M:
            raise ScenarioError(
                f"{section.source}: {where} is {math.hypot(east, north) / 1000:.0f} km from origin; "
                f"at most {MAX_OFFSET_M / 1000:.0f} km is supported"
            )
        return float(east), float(north)
    if not metric:
        raise ScenarioError(f"{section.source}: {where} needs east_m and north_m, or lat and lon")
    en = section.read_keys(LIMITS["metric"], {})
    return en["east_m"], en["north_m"]


def _wind(top: Section, vehicle: VehicleSpec, source: str) -> Wind:
    wind = Wind(**_read(top, "wind", _defaults(Wind), optional=True))
    if wind.speed_mps >= vehicle.speed_mps:
        raise ScenarioError(f"{source}: wind.speed_mps must be below vehicle.speed_mps ({vehicle.speed_mps:g}): "
                            f"got {wind.speed_mps:g}; the aircraft could not make way against it")
    return Wind(wind.speed_mps, wind.from_deg % 360.0, wind.noise_m_per_sqrt_s)


def _override_vehicle(top: Section, source: str) -> tuple[str, ...]:
    """``override_vehicle``: a list of scenario keys (`vehicle_params.OVERRIDABLE_KEYS`) whose stated value
    wins over what the vehicle's parameters say (`mavplan.scenario.from_vehicle`)."""
    raw = top.raw("override_vehicle", default=[])
    if raw is None:
        raw = []
    if not isinstance(raw, list):
        raise ScenarioError(f"{source}: override_vehicle must be a list of keys, got {kind_of(raw)}")
    keys: list[str] = []
    for i, key in enumerate(raw):
        if key not in OVERRIDABLE_KEYS:
            raise ScenarioError(f"{source}: override_vehicle[{i}] {kind_of(key)} is not a key a vehicle's parameters "
                                f"can contradict (allowed: {', '.join(OVERRIDABLE_KEYS)})")
        if key in keys:
            raise ScenarioError(f"{source}: override_vehicle[{i}] {key} is listed twice")
        keys.append(key)
    return tuple(keys)


def _check_steps(scenario: Scenario) -> None:
    """The flight the model simulates, ``max_time_s / dt_s`` steps, within MAX_STEPS (names the keys)."""
    nav = scenario.navigation
    steps = scenario.max_time_s / nav.dt_s
    if steps <= MAX_STEPS:
        return
    if scenario.planner.max_time_s is not None:
        why = f"planner.max_time_s {scenario.planner.max_time_s:g} s"
    else:
        why = (f"4 x the straight line {scenario.straight_line_m:.0f} m at {scenario.ground_speed_to_goal_mps:g} m/s "
               "over the ground (vehicle.speed_mps, wind)")
    raise ScenarioError(
        f"{scenario.source}: the model would simulate {steps:.3g} steps ({why} / navigation.dt_s {nav.dt_s:g}), "
        f"more than the {MAX_STEPS} allowed; raise navigation.dt_s or vehicle.speed_mps, or lower planner.max_time_s"
    )


def _towers(top: Section, origin: LocalFrame, source: str) -> tuple[Tower, ...]:
    raw = top.raw("towers", default=[])
    if raw is None:
        raw = []
    if not isinstance(raw, list):
        raise ScenarioError(f"{source}: towers must be a list, got {kind_of(raw)}")
    if len(raw) > MAX_TOWERS:
        raise ScenarioError(f"{source}: towers has {len(raw)} entries, more than the {MAX_TOWERS} allowed")
    towers = []
    seen: dict[str, int] = {}
    defaults = _defaults(Tower)
    for i, item in enumerate(raw):
        t = Section(item, source, f"towers[{i}]")
        east, north = _point(t, origin)
        tower_id = t.string("id", default=f"T{i + 1}")
        tower = Tower(id=tower_id, east_m=east, north_m=north, **t.read_keys(LIMITS["towers"], defaults))
        t.finish()
        if tower_id in seen:
            raise ScenarioError(f"{source}: towers[{i}].id {quote_untrusted(tower_id, 40)} repeats towers[{seen[tower_id]}].id")
        seen[tower_id] = i
        towers.append(tower)
    return tuple(towers)
