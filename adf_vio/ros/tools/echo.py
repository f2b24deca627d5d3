"""``adf-vio echo TOPIC``: print messages YAML-like, the way ``ros2 topic echo`` does.

ros2cli is not on PyPI; on machines with ROS 2 installed ``ros2 topic echo`` does the same.
The topic's type is discovered from the graph; the QoS follows its publishers (reliable when
all of them are, best effort otherwise).
"""

from __future__ import annotations

import array
import math
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from adf_vio.errors import DataError

_PLAIN = (bool, int, float, str, bytes)


def _scalar(value: Any) -> str:
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, float):
        if math.isnan(value):
            return '.nan'
        if math.isinf(value):
            return '.inf' if value > 0 else '-.inf'
        return repr(value)
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, np.floating):
        return _scalar(float(value))
    if isinstance(value, bytes):
        return repr(value)
    text = str(value)
    if text == '' or text.strip() != text or any(c in text for c in ':#{}[],&*!|>\'"%@`'):
        return "'" + text.replace("'", "''") + "'"
    if text.lower() in ('true', 'false', 'null', '~', 'yes', 'no'):
        return f"'{text}'"
    try:
        float(text)
    except ValueError:
        return text
    return f"'{text}'"


def _is_message(value: Any) -> bool:
    return hasattr(value, 'get_fields_and_field_types')


def _is_sequence(value: Any) -> bool:
    return isinstance(value, (list, tuple, array.array, np.ndarray))


def to_yaml_lines(
    value: Any, indent: int = 0, no_arr: bool = False, type_name: str = ''
) -> list[str]:
    """YAML-like lines for a message, sequence or scalar (``ros2 topic echo`` style).

    Args:
        value: A ROS message, a sequence or a scalar.
        indent: Spaces of indentation.
        no_arr: Print sequences as ``<sequence type: T, length: N>`` instead of their items.
        type_name: The field's ROS type (for ``no_arr``).

    Returns:
        The lines, without newlines.
    """
    pad = ' ' * indent
    lines: list[str] = []
    if _is_message(value):
        for name, ftype in value.get_fields_and_field_types().items():
            field = getattr(value, name)
            if _is_message(field):
                sub = to_yaml_lines(field, indent + 2, no_arr, ftype)
                lines.append(f'{pad}{name}:' if sub else f'{pad}{name}: {{}}')
                lines.extend(sub)
            elif _is_sequence(field):
                lines.extend(_sequence(name, field, indent, no_arr, ftype))
            else:
                lines.append(f'{pad}{name}: {_scalar(field)}')
        return lines
    if _is_sequence(value):
        if no_arr:
            return [f"{pad}'<sequence type: {type_name or 'unknown'}, length: {len(value)}>'"]
        return _sequence('', value, indent, no_arr, type_name)[1:] if len(value) else ['[]']
    return [f'{pad}{_scalar(value)}']


def _sequence(name: str, seq: Any, indent: int, no_arr: bool, ftype: str) -> list[str]:
    pad = ' ' * indent
    head = f'{pad}{name}:' if name else ''
    if no_arr:
        return [f"{head} '<sequence type: {ftype}, length: {len(seq)}>'"]
    if len(seq) == 0:
        return [f'{head} []']
    lines = [head]
    for item in seq:
        if _is_message(item):
            sub = to_yaml_lines(item, indent + 2, no_arr)
            lines.append(f'{pad}- {sub[0].lstrip()}')
            lines.extend(sub[1:])
        else:
            lines.append(f'{pad}- {_scalar(item)}')
    return lines


def select_field(msg: Any, path: str) -> Any:
    """The sub-field ``a.b.c`` of a message.

    Raises:
        DataError: A part of the path is not a field.
    """
    value = msg
    for part in [p for p in path.split('.') if p]:
        if _is_message(value) and part in value.get_fields_and_field_types():
            value = getattr(value, part)
        else:
            valid = ', '.join(value.get_fields_and_field_types()) if _is_message(value) else 'none'
            msg_ = f'--field {path}: no field {part!r} (valid: {valid})'
            raise DataError(msg_)
    return value


def format_message(msg: Any, no_arr: bool = False, field: str | None = None) -> str:
    """One message as ``ros2 topic echo`` prints it, ending with the ``---`` separator."""
    value = select_field(msg, field) if field else msg
    type_name = ''
    parts = [p for p in (field or '').split('.') if p]
    if parts:
        parent = select_field(msg, '.'.join(parts[:-1]))
        type_name = parent.get_fields_and_field_types()[parts[-1]]
    return '\n'.join([*to_yaml_lines(value, 0, no_arr, type_name), '---'])


def echo(
    topic: str,
    *,
    once: bool = False,
    no_arr: bool = False,
    field: str | None = None,
    count: int | None = None,
    timeout_s: float = 10.0,
    out: Any = None,
    ros_args: Sequence[str] = (),
) -> int:
    """Print messages on ``topic`` until Ctrl-C (or ``once`` / ``count``).

    Raises:
        DataError: The topic does not appear within ``timeout_s``, its type is not installed,
            or ``field`` is not a field.
    """
    import sys

    import rclpy
    from rclpy.executors import ExternalShutdownException

    from adf_vio.ros.qos import (
        ensure_dds_profile,
        message_class,
        publishers_reliable,
        sensor_qos,
        wait_for_topic_type,
    )

    out = sys.stdout if out is None else out
    ensure_dds_profile()
    rclpy.init(args=['adf_vio_echo', *ros_args])
    try:
        node = rclpy.create_node(f'adf_vio_echo_{int(time.time() * 1000) % 100000}')
        type_name = wait_for_topic_type(node, topic, timeout_s)
        if type_name is None:
            names = sorted(n for n, _ in node.get_topic_names_and_types())
            seen_ = ', '.join(names) or 'none'
            msg = f'{topic}: no such topic after {timeout_s:g} s (topics seen: {seen_})'
            raise DataError(msg)
        try:
            cls = message_class(type_name)
        except ImportError as exc:
            msg = f'{topic}: cannot import its type {type_name} ({exc})'
            raise DataError(msg) from None
        reliable = publishers_reliable(node, topic)
        limit = 1 if once else count
        seen = [0]
        errors: list[DataError] = []

        def on_msg(m: Any) -> None:
            if limit is not None and seen[0] >= limit:
                return
            try:
                print(format_message(m, no_arr, field), file=out, flush=True)
            except DataError as exc:
                errors.append(exc)
            seen[0] += 1

        node.create_subscription(cls, topic, on_msg, sensor_qos(reliable is not False, 100))
        while rclpy.ok() and (limit is None or seen[0] < limit) and not errors:
            rclpy.spin_once(node, timeout_sec=0.1)
        if errors:
            raise errors[0]
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        rclpy.try_shutdown()
    return 0
