"""Reading scenarios: TOML files, shipped scenario names, ``--set`` overrides, and validation
into a :class:`~stereotrack.sim.config.schema.ScenarioConfig` whose errors are one line naming
the file, the dotted key and the reason (:class:`~stereotrack.sim.errors.ConfigError`)."""

from __future__ import annotations

import difflib
import re
import tomllib
import types
import typing
from importlib import resources
from pathlib import Path
from typing import Any

import pydantic

from stereotrack.sim.config.schema import TARGET_TAGS, ScenarioConfig
from stereotrack.sim.errors import ConfigError

SCENARIO_DIR = resources.files("stereotrack.data") / "scenarios"
_FIELD_MESSAGE = re.compile(r"^(?:Value error, )?([a-z_][a-z0-9_]*): (.*)$", re.DOTALL)


def _format_loc(loc: tuple) -> str:
    """A pydantic error location as the dotted key a user writes: without the path kind's tag
    pydantic puts after ``target`` or a person's ``route``; an empty key shown as ``""``."""
    parts = [str(p) or '""' for p in loc]
    for i in range(len(parts) - 1, 0, -1):
        if parts[i - 1] in ("target", "route") and parts[i] in TARGET_TAGS:
            del parts[i]
    return ".".join(parts) or "(top level)"


def describe(exc: pydantic.ValidationError) -> tuple[str, str]:
    """The first problem of a validation error as (dotted key, reason). A rule that spans
    several fields reports ``field: reason``; that field is joined to the key."""
    errors = exc.errors()
    first = errors[0]
    loc = _format_loc(first["loc"])
    msg = first["msg"]
    kind = first["type"]
    if kind in ("extra_forbidden", "unexpected_keyword_argument"):
        msg = "unknown key"
    elif kind == "union_tag_not_found":
        loc, msg = f"{loc}.path", f"missing; one of {', '.join(TARGET_TAGS)}"
    elif kind in ("missing", "missing_argument"):
        msg = "missing"
    elif kind == "value_error":
        m = _FIELD_MESSAGE.match(msg)
        if m:
            field, msg = m.groups()
            loc = field if loc == "(top level)" else f"{loc}.{field}"
        else:
            msg = msg.removeprefix("Value error, ")
    elif "input" in first and kind.endswith("_type"):
        msg = f"{msg}, got {first['input']!r}"
    if len(errors) > 1:
        msg += f" (and {len(errors) - 1} more problem(s))"
    return loc, " ".join(msg.split())


def _fields(kind: Any) -> dict[str, Any]:
    """The fields of a pydantic model or pydantic dataclass (name → FieldInfo), else {}."""
    fields = getattr(kind, "__pydantic_fields__", None)
    return dict(fields) if isinstance(kind, type) and isinstance(fields, dict) else {}


def _kinds(annotation: Any) -> list[Any]:
    """The models or dataclasses an annotation can hold (a union or ``Annotated`` unwrapped)."""
    if _fields(annotation):
        return [annotation]
    origin = typing.get_origin(annotation)
    if origin is typing.Annotated:
        return _kinds(typing.get_args(annotation)[0])
    if origin in (typing.Union, types.UnionType):
        return [k for a in typing.get_args(annotation) for k in _kinds(a)]
    return []


def _item_kinds(annotation: Any) -> list[Any]:
    """:func:`_kinds`, and for a list (``scene.people``) the kinds of its items."""
    if typing.get_origin(annotation) is list:
        return [k for a in typing.get_args(annotation) for k in _kinds(a)]
    return _kinds(annotation)


def known_keys(section: list[str]) -> list[str]:
    """The keys a section of the scenario (dotted parts, ``[]`` for the top) can hold; for the
    target, the keys of every path kind."""
    kinds: list[Any] = [ScenarioConfig]
    for part in section:
        if part.isdigit():  # an item of a list (scene.people.0): its kind is the list's
            continue
        kinds = [k for kind in kinds if part in _fields(kind)
                 for k in _item_kinds(_fields(kind)[part].annotation)]  # fmt: skip
    return sorted({name for kind in kinds for name in _fields(kind)})


def key_unit(key: str) -> str | None:
    """The unit of a dotted scenario key, from its field's ``[unit] …`` description
    (``noise.sigma_d`` → ``px``); None if the key has no stated unit or is unknown."""
    *section, last = key.split(".")
    kinds: list[Any] = [ScenarioConfig]
    for part in section:
        kinds = [k for kind in kinds if part in _fields(kind)
                 for k in _kinds(_fields(kind)[part].annotation)]  # fmt: skip
    for kind in kinds:
        info = _fields(kind).get(last)
        text = (getattr(info, "description", None) or "").strip()
        if text.startswith("[") and "]" in text:
            return text[1 : text.index("]")]
    return None


def suggest(loc: str) -> str:
    """`` (did you mean KEY?)`` for an unknown dotted key close to a real one, else ``""``."""
    *section, last = loc.split(".")
    keys = known_keys(section)
    if last in keys:  # a key of another kind (a circle's key on a polyline): no near miss
        return ""
    near = difflib.get_close_matches(last, keys, n=1, cutoff=0.6)
    return f" (did you mean {'.'.join([*section, near[0]])}?)" if near else ""


RELATED = {"perception": ("world",)}
"""Keys whose rule spans other keys: an error at the key may be the others' doing."""


def blame(
    loc: str, source: str, overrides: list[str] | None = None, labels: dict | None = None
) -> str:
    """Who set the dotted key ``loc``: the last ``--set`` item (shown as ``labels[item]`` when
    given, e.g. ``--world model``) that set it, a section holding it, a key it holds, the
    ``path`` kind of its section (a circle's keys are wrong once --set made it a polyline) or
    a key of :data:`RELATED`; else ``source`` (the scenario file)."""
    related = RELATED.get(loc, ())
    for item in reversed(overrides or []):
        key = item.partition("=")[0].strip()
        section = key.rpartition(".")[0]
        if (
            loc == key
            or loc.startswith(key + ".")
            or key.startswith(loc + ".")
            or (key.endswith(".path") and loc.startswith(section + "."))
            or key in related
        ):
            return (labels or {}).get(item, f"--set {item!r}")
    return source


def validate(
    raw: dict[str, Any],
    source: str,
    overrides: list[str] | None = None,
    labels: dict[str, str] | None = None,
) -> ScenarioConfig:
    """Validate a raw mapping (from TOML) into a ScenarioConfig. An error names the ``--set``
    item that set the key when one did (:func:`blame`), else ``source``; an unknown key gets
    the nearest known one as a suggestion."""
    try:
        return ScenarioConfig.model_validate(raw)
    except pydantic.ValidationError as exc:
        loc, msg = describe(exc)
        if msg.startswith("unknown key"):
            msg = msg.replace("unknown key", "unknown key" + suggest(loc), 1)
        raise ConfigError(f"{blame(loc, source, overrides, labels)}: {loc}: {msg}") from None


def parse_override(item: str) -> tuple[list[str], Any]:
    """``KEY=VALUE`` (dotted key, TOML value; a bare word is a string) → (key parts, value)."""
    key, sep, text = item.partition("=")
    key = key.strip()
    if not sep or not key:
        raise ConfigError(f"--set {item!r}: expected KEY=VALUE, e.g. controller.d_d=1.0")
    try:
        value = tomllib.loads(f"v = {text.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = text.strip()
    except RecursionError:
        value = None
    if value is None or _too_deep({"v": value}) is not None:
        raise ConfigError(f"--set {_quote(item)}: the value is nested too deeply")
    parts = key.split(".")
    if any(not p for p in parts):
        raise ConfigError(f"--set {item!r}: malformed key {key!r}")
    if len(parts) > MAX_DEPTH:
        raise ConfigError(f"--set {_quote(item)}: the key has more than {MAX_DEPTH} parts")
    return parts, value


def _quote(item: str, limit: int = 80) -> str:
    """``item`` quoted for a message, shortened with an ellipsis past ``limit`` characters."""
    return repr(item) if len(item) <= limit else repr(item[: limit - 1]) + "…"


def apply_overrides(raw: dict[str, Any], overrides: list[str]) -> dict[str, Any]:
    """Return a copy of ``raw`` with ``--set`` items applied (nested dicts created as needed)."""
    out = _deep_copy(raw)
    for item in overrides:
        parts, value = parse_override(item)
        node = out
        for p in parts[:-1]:
            child = node.setdefault(p, {})
            if not isinstance(child, dict):
                raise ConfigError(f"--set {item!r}: {p!r} is a value, not a section")
            node = child
        node[parts[-1]] = value
    return out


def _deep_copy(d: dict[str, Any]) -> dict[str, Any]:
    return {k: _deep_copy(v) if isinstance(v, dict) else v for k, v in d.items()}


def scenario_names() -> list[str]:
    """Names of the shipped scenarios (``data/scenarios/*.toml``), sorted."""
    return sorted(p.name[:-5] for p in SCENARIO_DIR.iterdir() if p.name.endswith(".toml"))


def scenario_path(name_or_path: str) -> Path:
    """A shipped scenario name or a path to a TOML file → the file's path."""
    if name_or_path in scenario_names():
        return Path(str(SCENARIO_DIR / f"{name_or_path}.toml"))
    path = Path(name_or_path)
    try:
        exists, is_file = path.exists(), path.is_file()
    except (OSError, ValueError) as exc:  # a name too long for the file system, a NUL byte
        raise ConfigError(f"{name_or_path}: not a usable file name ({exc})") from None
    if path.suffix == ".toml" or exists:
        if not is_file:
            what = "a folder, not a scenario file" if path.is_dir() else "no such scenario file"
            raise ConfigError(f"{name_or_path}: {what}")
        return path
    raise ConfigError(
        f"{name_or_path}: not a shipped scenario (try: {', '.join(scenario_names())}) "
        "nor a .toml file"
    )


MAX_DEPTH = 16
"""The deepest nesting of tables and arrays a TOML file may have (a scenario needs 5: a
``[[scene.people]]`` route's waypoints); deeper is refused before anything recurses into it."""


def read_toml(path: Path) -> dict[str, Any]:
    """Read a TOML file; a syntax or encoding problem is a one-line ConfigError naming it. A
    UTF-8 byte-order mark (some Windows editors write one) is skipped."""
    try:
        data = Path(path).read_bytes()
    except IsADirectoryError:
        raise ConfigError(f"{path}: a folder, not a TOML file") from None
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such file") from None
    except (OSError, ValueError) as exc:
        raise ConfigError(f"{path}: cannot read: {exc}") from None
    try:
        text = data.decode("utf-8").removeprefix("\ufeff")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{path}: not a UTF-8 text file (byte {exc.start})") from None
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from None
    except RecursionError:
        raise ConfigError(f"{path}: not valid TOML: nested too deeply") from None
    deep = _too_deep(raw)
    if deep is not None:
        raise ConfigError(f"{path}: {deep}: nested more than {MAX_DEPTH} tables or arrays deep")
    return raw


def _too_deep(raw: dict[str, Any]) -> str | None:
    """The dotted key at which ``raw`` first nests deeper than :data:`MAX_DEPTH`, else None
    (walked without recursion, so that any depth is safe)."""
    todo: list[tuple[Any, tuple[str, ...]]] = [(raw, ())]
    while todo:
        node, where = todo.pop()
        if len(where) > MAX_DEPTH:
            return ".".join(where[:MAX_DEPTH]) + ".…"
        items = node.items() if isinstance(node, dict) else enumerate(node)
        for k, v in items:
            if isinstance(v, dict | list):
                todo.append((v, (*where, str(k))))
    return None


def load_scenario(
    name_or_path: str, overrides: list[str] | None = None, labels: dict[str, str] | None = None
) -> ScenarioConfig:
    """Load a shipped scenario or a TOML file, apply ``--set`` overrides, validate (errors
    name an override as ``labels[item]`` when given, else as ``--set 'item'``).

    Relative ``.fis`` paths are resolved against the scenario file's folder, so the resolved
    configuration works from any working directory.
    """
    path = scenario_path(name_or_path)
    raw = apply_overrides(read_toml(path), overrides or [])
    controller = raw.get("controller")
    if isinstance(controller, dict):
        for key in ("distance_fis", "angle_fis"):
            value = controller.get(key)
            if isinstance(value, str) and not Path(value).is_absolute():
                candidate = path.parent / value
                if candidate.is_file():
                    controller[key] = str(candidate.resolve())
    return validate(raw, str(path), overrides, labels)


def scenario_description(name: str) -> str:
    """The one-line description of a shipped scenario (its ``description`` key)."""
    return str(read_toml(scenario_path(name)).get("description", ""))
