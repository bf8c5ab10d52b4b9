"""
ament_python package; also a plain pip-installable distribution.

ROS packages (rclpy, message packages) are deliberately not in install_requires:
in a ROS 2 install they come from the distribution (package.xml), here from the
ros-jazzy-* wheels in requirements.txt.
"""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'rfnn_control'
NODES = ['plant_node', 'controller_node', 'trajectory_node', 'recorder_node']

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    # the flat layout said as such: `pip install -e .` then extends sys.path with this folder
    # (a .pth file) instead of a meta path finder that warns at every install
    package_dir={'': '.'},
    data_files=[
        ('share/ament_index/resource_index/packages', [f'resource/{PACKAGE}']),
        (f'share/{PACKAGE}', ['package.xml']),
        (f'share/{PACKAGE}/config', glob('config/*.yaml')),
        (f'share/{PACKAGE}/config/studies', glob('config/studies/*.yaml')),
        (f'share/{PACKAGE}/config/ros2_control', glob('config/ros2_control/*.yaml')),
        (f'share/{PACKAGE}/config/tunes', glob('config/tunes/*.yaml')),
        (f'share/{PACKAGE}/config/tuned/paper', glob('config/tuned/paper/*.yaml')),
        (f'share/{PACKAGE}/config/tuned/realistic', glob('config/tuned/realistic/*.yaml')),
        (f'share/{PACKAGE}/urdf', glob('urdf/*.urdf')),
        (f'share/{PACKAGE}/foxglove', glob('foxglove/*.json')),
    ],
    install_requires=['setuptools', 'numpy', 'numba', 'pyyaml', 'matplotlib', 'tqdm', 'markdown',
                      'mcap', 'mcap-ros2-support', 'rosbags'],
    zip_safe=True,
    maintainer='rfnn_control developers',
    maintainer_email='dev@rfnn.local',
    description='Backstepping + RFNN control of a two-link arm with friction and deadzone',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [f'{n} = {PACKAGE}.ros.{n}:main' for n in NODES]
        + ['rfnn = rfnn_control.tools.cli:main',
           'foxglove_node = rfnn_control.ros.foxglove_node:main'],
    },
)
