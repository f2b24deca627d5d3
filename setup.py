"""Install adf_vio as an ament_python package (colcon) or a plain pip package."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'adf_vio'

setup(
    name=PACKAGE,
    version='0.1.0',
    description='Stereo VIO with moment-matching (ADF / cubature) or EKF inference',
    license='Apache-2.0',
    python_requires='>=3.10',
    packages=find_packages(include=[PACKAGE, f'{PACKAGE}.*']),
    package_data={PACKAGE: ['py.typed', 'data/*.yaml', 'data/*.json']},
    data_files=[
        ('share/ament_index/resource_index/packages', [f'resource/{PACKAGE}']),
        (f'share/{PACKAGE}', ['package.xml']),
        (f'share/{PACKAGE}/config', glob('config/*.yaml') + glob('config/*.rviz')),
        (f'share/{PACKAGE}/launch', glob('launch/*.launch.py')),
    ],
    # Core dependencies; the ROS 2 wheels are a separate set (requirements/ros.txt).
    install_requires=[
        'numpy',
        'scipy',
        'opencv-python-headless',
        'pyyaml',
        'rosbags',
        'matplotlib',
        'tqdm',
        'joblib',
        'threadpoolctl',
    ],
    zip_safe=True,
    entry_points={
        'console_scripts': [
            'adf-vio = adf_vio.cli:main',
            'vio_node = adf_vio.ros.entry:vio_node',
            'bag_replay = adf_vio.ros.entry:bag_replay',
        ],
    },
)
