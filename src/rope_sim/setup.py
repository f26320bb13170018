"""Build script of the rope_sim ROS 2 package (ament_python).

The data the package installs (``config/``, ``levels/``, ``scenarios/``) lives at the repository
root. ``src/rope_sim/{config,levels,scenarios}`` are committed symlinks to those folders, so every
path below stays inside the package directory: setuptools and colcon (with and without
``--symlink-install``) only ever see paths relative to this file, never ``..``.
"""
import os
from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'rope_sim'
HERE = os.path.dirname(os.path.abspath(__file__))


def _tree(src, patterns):
    """Map every file under ``src`` matching ``patterns`` to ``share/<pkg>/<src>/<subdir>``.

    Paths are relative to this file, as setuptools requires for ``data_files``; colcon runs
    setup.py with the package directory as the working directory.
    """
    by_dir = {}
    root = os.path.join(HERE, src)
    for pattern in patterns:
        for path in glob(os.path.join(root, '**', pattern), recursive=True):
            if not os.path.isfile(path):
                continue
            rel = os.path.relpath(path, HERE)
            sub = os.path.relpath(os.path.dirname(path), root)
            dest = os.path.normpath(os.path.join('share', PACKAGE, src, sub))
            by_dir.setdefault(dest, []).append(rel)
    return [(dest, sorted(files)) for dest, files in sorted(by_dir.items())]


setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*', 'tests', 'tests.*']),
    # The loopback Fast DDS profile is read next to its module (rope_sim.adapters.ros_env).
    package_data={'rope_sim.adapters.ros': ['*.xml']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        ('share/' + PACKAGE + '/launch', sorted(glob('launch/*.launch.py', root_dir=HERE))),
        *_tree('config', ['*.yaml']),
        *_tree('levels', ['*.tmx', '*.tsx', '*.png']),
        *_tree('scenarios', ['*.yaml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='rope_sim maintainers',
    maintainer_email='rope_sim@example.com',
    description='Rope physics in a 2D platformer scene with ROS 2 nodes and Rerun logging.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'sim = rope_sim.sim:main',
            'teleop_keyboard = rope_sim.teleop_keyboard:main',
            'scenario = rope_sim.scenario:main',
            'replay = rope_sim.replay:main',
            'bench = rope_sim.bench:main',
        ],
    },
)
