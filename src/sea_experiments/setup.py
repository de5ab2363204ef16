import sys
from glob import glob
from pathlib import Path

from setuptools import find_packages, setup

package_name = 'sea_experiments'

# The parameter files config/<profile>_<clock_mode>.yaml are generated here, when the
# package is built or installed, from the derivation the main job uses
# (sea_experiments.bench.node_parameters): they are never kept in the sources.
# (colcon also reads this file to inspect the package, before anything is built:
# then nothing is generated.)
_BUILDS = {'build', 'build_py', 'install', 'install_data', 'develop', 'symlink_data',
           'bdist_wheel', 'bdist_egg'}
config_files = []
if _BUILDS.intersection(sys.argv[1:]):
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from sea_experiments.bench import write_config_files

    config_files = [str(p) for p in write_config_files(Path('build', 'generated_config'))]

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/launch', sorted(glob('launch/*.launch.py'))),
        ('share/' + package_name + '/config', config_files),
    ],
    install_requires=['setuptools'],
    zip_safe=False,
    maintainer='SEA bench developers',
    maintainer_email='sea-bench@example.org',
    description=open('package.xml').read().split('<description>')[1].split('</description>')[0],
    license='MIT',
    tests_require=['pytest'],
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'sequencer = sea_experiments.sequencer_node:main',
            'run_experiment = sea_experiments.cli.run_experiment:main',
        ],
    },
)
