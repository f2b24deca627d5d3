"""The Python modules vio_node and bag_replay need, and the one-line error when one is missing.

A colcon build does not install them (rosdep or pip does): a missing one used to end
``ros2 run`` in a ``ModuleNotFoundError`` traceback. Standard library only, so that it runs
before any of them is imported.
"""

from __future__ import annotations

import importlib.util

#: Python modules the executables need (module -> what provides it), checked at start: a
#: colcon build does not install them, and a missing one was a ModuleNotFoundError traceback.
REQUIRED = {
    'numpy': 'numpy',
    'cv2': 'OpenCV',
    'yaml': 'PyYAML',
    'scipy': 'SciPy',
    'rosbags': 'rosbags',
}
#: How to install them, named in the error.
INSTALL = (
    'rosdep install --from-paths src -y --ignore-src (in the colcon workspace), or where there '
    'is no rosdep: pip install -r src/adf_vio/requirements/core.txt'
)


def missing_module_text(name: str) -> str:
    """The one-line error for a missing Python module."""
    what = REQUIRED.get(name.split('.', maxsplit=1)[0])
    also = f' ({what})' if what and what != name else ''
    return f'missing Python module {name!r}{also}; install the dependencies: {INSTALL}'


def missing_modules(names: tuple[str, ...] = tuple(REQUIRED)) -> list[str]:
    """The modules among ``names`` that cannot be imported (found without importing them)."""
    missing = []
    for name in names:
        try:
            if importlib.util.find_spec(name) is None:
                missing.append(name)
        except (ImportError, ValueError):
            missing.append(name)
    return missing
