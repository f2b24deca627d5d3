"""What launch/vio.launch.py decides before it starts anything (plain functions, no launch).

``rviz:=true`` on a machine without rviz2 used to start vio_node, then fail on rviz2 and leave
the node running as an orphan: the launch file now asks :func:`rviz_problem` first and starts
nothing when it answers.
"""

from __future__ import annotations

import os
from collections.abc import Callable

#: The values launch's IfCondition reads as true (case-insensitive).
TRUE = ('true', '1')


def rviz_problem(rviz: str, package_prefix: Callable[[str], str]) -> str | None:
    """Why the launch cannot start rviz2, or None (also when ``rviz`` is not true).

    Args:
        rviz: The ``rviz`` launch argument.
        package_prefix: ``ament_index_python.packages.get_package_prefix`` (raises when the
            package is not installed).
    """
    if rviz.strip().lower() not in TRUE:
        return None
    try:
        prefix = package_prefix('rviz2')
    except Exception:  # PackageNotFoundError (a KeyError), or no ament index at all
        return (
            'rviz:=true but the rviz2 package is not installed (apt install ros-jazzy-rviz2, '
            'or launch with rviz:=false); nothing started'
        )
    exe = os.path.join(prefix, 'lib', 'rviz2', 'rviz2')
    if not os.access(exe, os.X_OK):
        return f'rviz:=true but {exe} is not an executable; nothing started'
    return None
