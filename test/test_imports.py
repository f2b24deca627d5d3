"""The core imports without rclpy; the ROS adapter is the only rclpy importer."""

from __future__ import annotations

import pkgutil
import subprocess
import sys

import adf_vio

CORE = ['gaussian', 'geometry', 'vio', 'io', 'sim', 'eval', 'commands']


def core_modules() -> list[str]:
    names = ['adf_vio', 'adf_vio.cli', 'adf_vio.errors']
    for info in pkgutil.walk_packages(adf_vio.__path__, 'adf_vio.'):
        if info.name.split('.')[1] in CORE:
            names.append(info.name)
    return names


def test_every_core_module_imports_when_rclpy_cannot_be_imported() -> None:
    blocker = (
        'import sys, importlib.abc\n'
        'class Block(importlib.abc.MetaPathFinder):\n'
        '    def find_spec(self, name, path=None, target=None):\n'
        "        if name.split('.')[0] in ('rclpy', 'rosidl_runtime_py', 'sensor_msgs'):\n"
        "            raise ImportError(f'{name} blocked by the test')\n"
        'sys.meta_path.insert(0, Block())\n'
        'import importlib\n'
        f'for m in {core_modules()!r}:\n'
        '    importlib.import_module(m)\n'
        "assert 'rclpy' not in sys.modules\n"
        "print('imported', len(sys.modules))\n"
    )
    result = subprocess.run(
        [sys.executable, '-c', blocker], capture_output=True, text=True, check=False
    )
    assert result.returncode == 0, result.stderr
    assert 'imported' in result.stdout


def test_the_core_module_list_covers_every_subpackage() -> None:
    names = core_modules()
    for sub in CORE:
        assert any(n.startswith(f'adf_vio.{sub}') for n in names), sub
