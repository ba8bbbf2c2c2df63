"""
What rosbag2 stores beside the messages, built from the installed interface files.

Three things, each in the form rosbag2's MCAP storage (ROS 2 Jazzy) writes it:

- :func:`message_definition`: the schema text of a message type, encoding ``ros2msg``. The
  type's own ``.msg`` file as installed (comments kept), then, for every type it depends on,
  recursively, depth first, each type once, the dependencies of one definition in sorted
  order: an empty line, a line of 80 ``=``, ``MSG: <type as written in the field>`` and that
  type's ``.msg`` file. That is the layout of rosbag2's ``LocalMessageDefinitionSource``
  (rosbag2_cpp, Jazzy) and of ``docs/message_definition_encoding.md`` in the rosbag2 sources.
- :func:`offered_qos_profiles_yaml`: the channel metadata ``offered_qos_profiles``, a YAML
  sequence of QoS profiles as rosbag2_storage's ``qos.cpp`` writes it for metadata version
  9 (policies by name, durations as ``sec``/``nsec``, no trailing newline).
- :func:`type_hash`: the channel metadata ``topic_type_hash``, the ``RIHS01_...`` hash
  rosidl computed when the package was built (``share/<pkg>/msg/<Type>.json``); the same
  string the ROS graph reports for a publisher of the type.

The files are found through the ament index: ``share/<pkg>/`` under each prefix of
``AMENT_PREFIX_PATH`` that lists the package, then this interpreter's prefix (where the
PyPI wheels install them). No rclpy import: this works wherever the files are installed.
"""

from __future__ import annotations

import functools
import json
import os
from pathlib import Path
import sys

DELIMITER = '=' * 80
PRIMITIVE_TYPES = frozenset((
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
    'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring'))

# rmw's policy enumerations (rmw/types.h; rclpy's QoS*Policy values are the same) and the
# names rmw_qos_*_policy_to_str gives them, which rosbag2 writes from metadata version 9 on
HISTORY = {0: 'system_default', 1: 'keep_last', 2: 'keep_all', 3: 'unknown'}
RELIABILITY = {0: 'system_default', 1: 'reliable', 2: 'best_effort', 3: 'unknown',
               4: 'best_available'}
DURABILITY = {0: 'system_default', 1: 'transient_local', 2: 'volatile', 3: 'unknown',
              4: 'best_available'}
LIVELINESS = {0: 'system_default', 1: 'automatic', 3: 'manual_by_topic', 4: 'unknown',
              5: 'best_available'}
QOS_KEYS = ('history', 'depth', 'reliability', 'durability', 'deadline', 'lifespan',
            'liveliness', 'liveliness_lease_duration', 'avoid_ros_namespace_conventions')


class DefinitionNotFoundError(LookupError):
    """A message type whose ``.msg`` file is not installed (or a malformed type name)."""


def split_type(type_name: str) -> tuple[str, str]:
    """
    Split a type name into package and type, e.g. ``('sensor_msgs', 'JointState')``.

    From ``sensor_msgs/msg/JointState`` or ``sensor_msgs/JointState``.
    """
    parts = type_name.split('/')
    if len(parts) == 3 and parts[1] == 'msg':
        parts = [parts[0], parts[2]]
    if len(parts) != 2 or not all(p and (p.replace('_', '').isalnum()) for p in parts):
        raise DefinitionNotFoundError(f'not a message type name: {type_name!r}')
    return parts[0], parts[1]


def _prefixes() -> list[str]:
    env = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    return env + [sys.prefix]


def share_directory(package: str) -> Path:
    """
    Return ``<prefix>/share/<package>`` of the first prefix whose ament index lists it.

    Else of the first whose ``share/<package>`` exists; :class:`DefinitionNotFoundError` if
    none.
    """
    fallback = None
    for prefix in _prefixes():
        share = Path(prefix, 'share', package)
        if Path(prefix, 'share', 'ament_index', 'resource_index', 'packages', package).exists():
            return share
        if fallback is None and share.is_dir():
            fallback = share
    if fallback is None:
        raise DefinitionNotFoundError(f'package {package!r} not found under the prefixes '
                                      f'{_prefixes()} (AMENT_PREFIX_PATH)')
    return fallback


@functools.lru_cache(maxsize=None)
def _msg_text(package: str, name: str) -> str:
    path = share_directory(package) / 'msg' / f'{name}.msg'
    try:
        return path.read_text(encoding='utf-8')
    except OSError:
        raise DefinitionNotFoundError(f'{package}/msg/{name}: no {path}') from None


def definition_dependencies(text: str, package: str) -> list[str]:
    """
    Return the non-primitive field types of a ``.msg`` text, sorted, each once.

    A type is named as the field writes it (``std_msgs/Header``); a type without a package
    (``Vector3`` in ``geometry_msgs/Accel``) gets the package of the definition. Constants
    have primitive types, so they add nothing.
    """
    deps = set()
    for line in text.splitlines():
        line = line.split('#', 1)[0].strip()
        if not line:
            continue
        field_type = line.split(None, 1)[0]
        field_type = field_type.split('[', 1)[0].split('<', 1)[0]  # arrays, bounded strings
        if not field_type or field_type in PRIMITIVE_TYPES:
            continue
        deps.add(field_type if '/' in field_type else f'{package}/{field_type}')
    return sorted(deps)


@functools.lru_cache(maxsize=None)
def message_definition(type_name: str) -> str:
    """Return the complete ``ros2msg`` definition of ``type_name`` (see the module docstring)."""
    seen = set()

    def text_of(name: str, depth: int) -> str:
        if depth > 50:
            raise DefinitionNotFoundError(f'{type_name}: dependencies nested too deep')
        package, short = split_type(name)
        text = _msg_text(package, short)
        for dep in definition_dependencies(text, package):
            if dep not in seen:
                seen.add(dep)
                text += f'\n{DELIMITER}\nMSG: {dep}\n' + text_of(dep, depth + 1)
        return text

    return text_of(type_name, 0)


@functools.lru_cache(maxsize=None)
def type_hash(type_name: str) -> str:
    """
    Return the ``RIHS01_...`` type hash rosidl stored for ``type_name``.

    Or '' if none is installed (rosbag2 then writes an empty ``topic_type_hash`` too).
    """
    try:
        package, short = split_type(type_name)
        path = share_directory(package) / 'msg' / f'{short}.json'
        doc = json.loads(path.read_text(encoding='utf-8'))
    except (DefinitionNotFoundError, OSError, ValueError):
        return ''
    full = f'{package}/msg/{short}'
    for entry in doc.get('type_hashes', ()):
        if entry.get('type_name') == full:
            return str(entry.get('hash_string', ''))
    return ''


def clear_caches() -> None:
    """
    Forget the ``.msg`` texts, definitions and type hashes read so far.

    Each is read from the installed files once per process; call this after those files or
    ``AMENT_PREFIX_PATH`` changed (a test that installs definitions of its own does).
    """
    for cached in (_msg_text, message_definition, type_hash):
        cached.cache_clear()


# ---------------------------------------------------------------------------- QoS
def _policy(value, names: dict, what: str) -> str:
    if isinstance(value, str):
        if value not in names.values():
            raise ValueError(f'{what}: unknown policy {value!r}')
        return value
    try:
        return names[int(value)]
    except (KeyError, TypeError, ValueError):
        raise ValueError(f'{what}: unknown policy {value!r}') from None


def _duration(value, what: str) -> tuple[int, int]:
    """
    Return (sec, nsec) of a duration.

    The duration given as integer ns, an object with ``nanoseconds`` (rclpy's Duration),
    or a (sec, nsec) pair or mapping.
    """
    if isinstance(value, dict):
        return int(value['sec']), int(value['nsec'])
    if isinstance(value, (tuple, list)):
        return int(value[0]), int(value[1])
    ns = getattr(value, 'nanoseconds', value)
    if isinstance(ns, bool) or not isinstance(ns, int) or ns < 0:
        raise ValueError(f'{what}: a duration must be >= 0 ns, got {value!r}')
    return divmod(ns, 1_000_000_000)


def qos_profile_dict(profile) -> dict:
    """
    Return a QoS profile as the mapping rosbag2 writes.

    Keys in its order, policies by name, durations as ``{'sec', 'nsec'}``.

    ``profile``: an object with rclpy ``QoSProfile``'s attributes (policies as enums or
    ints, durations as ``Duration`` or integer ns) or a mapping with the same keys.
    """
    get = profile.get if isinstance(profile, dict) else functools.partial(getattr, profile)
    out = {
        'history': _policy(get('history'), HISTORY, 'history'),
        'depth': int(get('depth')),
        'reliability': _policy(get('reliability'), RELIABILITY, 'reliability'),
        'durability': _policy(get('durability'), DURABILITY, 'durability'),
    }
    for key in ('deadline', 'lifespan'):
        sec, nsec = _duration(get(key), key)
        out[key] = {'sec': sec, 'nsec': nsec}
    out['liveliness'] = _policy(get('liveliness'), LIVELINESS, 'liveliness')
    sec, nsec = _duration(get('liveliness_lease_duration'), 'liveliness_lease_duration')
    out['liveliness_lease_duration'] = {'sec': sec, 'nsec': nsec}
    out['avoid_ros_namespace_conventions'] = bool(get('avoid_ros_namespace_conventions'))
    return out


def offered_qos_profiles_yaml(profiles) -> str:
    """
    Return the ``offered_qos_profiles`` channel metadata.

    A block YAML sequence, one profile per item, laid out as yaml-cpp's ``YAML::Dump`` lays out
    rosbag2's QoS nodes (two-space indent, ``- `` items, no trailing newline); '' for no profile.
    """
    lines = []
    for profile in profiles:
        d = qos_profile_dict(profile)
        first = True
        for key in QOS_KEYS:
            lead = '- ' if first else '  '
            first = False
            value = d[key]
            if isinstance(value, dict):
                lines.append(f'{lead}{key}:')
                lines.append(f"    sec: {value['sec']}")
                lines.append(f"    nsec: {value['nsec']}")
            elif isinstance(value, bool):
                lines.append(f"{lead}{key}: {'true' if value else 'false'}")
            else:
                lines.append(f'{lead}{key}: {value}')
    return '\n'.join(lines)
