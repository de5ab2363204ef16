from setuptools import find_packages, setup

package_name = 'sea_bench'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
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
            'bench_run = sea_bench.cli.bench_run:main',
            'bench_nodes = sea_bench.bench_nodes:main',
            'thesis_figures = sea_bench.cli.thesis_figures:main',
        ],
    },
)
