"""Configuration: typed dataclass defaults, overridable by YAML files under ``configs/``.

The dataclass defaults are the source of truth; ``configs/hsr.yaml`` mirrors them for users to
copy and edit (a test keeps the two equal). Unknown keys and wrong types are a :class:`ConfigError`.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

import yaml

from doorlog.errors import ConfigError

C = TypeVar("C")


@dataclass(frozen=True)
class TopicConfig:
    """HSR topic names. Lists are candidates tried in order: the first present in the log wins."""

    rgb: list[str] = field(
        default_factory=lambda: [
            "/hsrb/head_rgbd_sensor/rgb/image_rect_color",
            "/hsrb/head_rgbd_sensor/rgb/image_raw",
            "/hsrb/head_rgbd_sensor/rgb/image_rect_color/compressed",
            "/hsrb/head_rgbd_sensor/rgb/image_raw/compressed",
        ]
    )
    depth: list[str] = field(
        default_factory=lambda: [
            "/hsrb/head_rgbd_sensor/depth_registered/image_rect_raw",
            "/hsrb/head_rgbd_sensor/depth_registered/image_raw",
            "/hsrb/head_rgbd_sensor/depth_registered/image_rect_raw/compressedDepth",
        ]
    )
    camera_info: list[str] = field(
        default_factory=lambda: [
            "/hsrb/head_rgbd_sensor/rgb/camera_info",
            "/hsrb/head_rgbd_sensor/depth_registered/camera_info",
        ]
    )
    points: list[str] = field(
        default_factory=lambda: ["/hsrb/head_rgbd_sensor/depth_registered/rectified_points"]
    )
    joint_states: list[str] = field(default_factory=lambda: ["/hsrb/joint_states"])
    wrench: list[str] = field(
        default_factory=lambda: ["/hsrb/wrist_wrench/raw", "/hsrb/wrist_wrench/compensated"]
    )
    odom: list[str] = field(default_factory=lambda: ["/hsrb/odom"])
    tf: str = "/tf"
    tf_static: str = "/tf_static"
    robot_description: str = "/robot_description"


@dataclass(frozen=True)
class FrameConfig:
    """RGB-D frame assembly and TF lookups."""

    pair_tolerance_s: float = 0.02  # max |RGB stamp - depth stamp| for a pair
    odom_frame: str = "odom"
    map_frame: str = "map"  # when TF has it: the semantic map's frame (info.json map_from_odom)
    camera_frame: str = ""  # empty: the RGB image's header frame_id
    tf_max_gap_s: float = 1.0  # longer gaps between TF samples are lookup failures
    depth_min_m: float = 0.05
    depth_max_m: float = 10.0


@dataclass(frozen=True)
class LogConfig:
    topics: TopicConfig = field(default_factory=TopicConfig)
    frames: FrameConfig = field(default_factory=FrameConfig)


def _coerce(tp: Any, value: Any, where: str) -> Any:
    origin = typing.get_origin(tp)
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise ConfigError(f"{where}: expected a mapping, got {type(value).__name__}")
        return from_dict(tp, value, where)
    if origin is list:
        (item,) = typing.get_args(tp)
        if isinstance(value, str):
            value = [value]
        if not isinstance(value, list):
            raise ConfigError(f"{where}: expected a list, got {type(value).__name__}")
        return [_coerce(item, v, f"{where}[{i}]") for i, v in enumerate(value)]
    if origin is tuple:  # fixed-length tuples; a pair is a [low, high] range
        args = typing.get_args(tp)
        if not isinstance(value, list | tuple) or len(value) != len(args):
            raise ConfigError(f"{where}: expected a list of {len(args)} values, got {value!r}")
        out = tuple(_coerce(a, v, where) for a, v in zip(args, value, strict=True))
        if len(out) == 2 and out[0] > out[1]:
            raise ConfigError(f"{where}: range [{out[0]}, {out[1]}] has low > high")
        return out
    if origin in (typing.Union, types.UnionType):
        args = typing.get_args(tp)
        if value is None and type(None) in args:
            return None
        return _coerce(next(a for a in args if a is not type(None)), value, where)
    if tp is Any:
        return value
    if tp is bool:
        if isinstance(value, bool):
            return value
        raise ConfigError(f"{where}: expected true/false, got {value!r}")
    if tp is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        raise ConfigError(f"{where}: expected an integer, got {value!r}")
    if tp is float:
        if isinstance(value, int | float) and not isinstance(value, bool):
            return float(value)
        raise ConfigError(f"{where}: expected a number, got {value!r}")
    if tp is str:
        if isinstance(value, str):
            return value
        raise ConfigError(f"{where}: expected a string, got {value!r}")
    raise ConfigError(f"{where}: unsupported value {value!r}")


def bounded(
    default: Any,
    *,
    ge: float | None = None,
    gt: float | None = None,
    le: float | None = None,
    choices: tuple[Any, ...] | None = None,
) -> Any:
    """A dataclass field with a default and the values :func:`from_dict` accepts for it."""
    limits = {
        k: v for k, v in (("ge", ge), ("gt", gt), ("le", le), ("choices", choices)) if v is not None
    }
    return field(default=default, metadata={"limits": limits})


def _check_limits(value: Any, limits: dict[str, Any], where: str) -> None:
    if value is None:
        return
    if "choices" in limits and value not in limits["choices"]:
        known = ", ".join(str(c) for c in limits["choices"])
        raise ConfigError(f"{where}: {value!r} is not one of {known}")
    bad = (
        ("ge" in limits and value < limits["ge"] and f">= {limits['ge']}")
        or ("gt" in limits and value <= limits["gt"] and f"> {limits['gt']}")
        or ("le" in limits and value > limits["le"] and f"<= {limits['le']}")
    )
    if bad:
        raise ConfigError(f"{where}: {value!r} is out of range (must be {bad})")


def from_dict(cls: type[C], data: dict[str, Any], where: str = "config") -> C:
    """Build dataclass ``cls`` from ``data`` over its defaults; unknown keys, wrong types and
    values outside a field's limits (:func:`bounded`) are a :class:`ConfigError`."""
    if not isinstance(data, dict):
        raise ConfigError(f"{where}: expected a mapping, got {type(data).__name__}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    unknown = set(data) - set(fields)
    if unknown:
        raise ConfigError(
            f"{where}: unknown key(s) {', '.join(sorted(map(str, unknown)))} (known: {', '.join(sorted(fields))})"
        )
    kwargs = {}
    for k, v in data.items():
        kwargs[k] = _coerce(hints[k], v, f"{where}.{k}")
        _check_limits(kwargs[k], fields[k].metadata.get("limits", {}), f"{where}.{k}")
    return cls(**kwargs)


def to_dict(obj: Any) -> dict[str, Any]:
    return dataclasses.asdict(obj)


def load_yaml(path: str | Path | None) -> dict[str, Any]:
    if path is None:
        return {}
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"{p}: no such config file")
    try:
        data = yaml.safe_load(p.read_text()) or {}
    except yaml.YAMLError as exc:
        raise ConfigError(f"{p}: not valid YAML ({str(exc).splitlines()[0]})") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{p}: expected a mapping at the top level")
    return data


def load_config(cls: type[C], path: str | Path | None = None, section: str | None = None) -> C:
    """Defaults of ``cls`` overridden by the YAML file ``path`` (optionally its ``section``)."""
    data = load_yaml(path)
    if section is not None:
        data = data.get(section, {}) or {}
    return from_dict(cls, data, str(path) if path else "config")


def repo_configs_dir() -> Path:
    """The default configuration files' folder (package data, :mod:`doorlog.resources`)."""
    from doorlog.resources import configs_dir

    return configs_dir()
