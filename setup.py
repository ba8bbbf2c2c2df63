from glob import glob

from setuptools import find_packages
from setuptools import setup

package_name = 'maglev_sim_ros'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages',
            ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config',
            sorted(glob('config/*.yaml')) + sorted(glob('config/*.json'))),
    ],
    # Runtime dependencies come from package.xml (rosdep/apt on a ROS machine);
    # the pinned PyPI wheels for a plain venv are in requirements.txt.
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='maglev_sim_ros maintainers',
    maintainer_email='maglev-sim@example.com',
    keywords=['ROS'],
    classifiers=[
        'Intended Audience :: Developers',
        'Programming Language :: Python',
        'Topic :: Scientific/Engineering :: Physics',
    ],
    description='Maglev vehicle / elevated guideway simulator with ROS 2 nodes.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'study = maglev_sim_ros.tools.study:main',
            'sim = maglev_sim_ros.ros.sim_node:main',
            'gap_controller = maglev_sim_ros.ros.gap_controller_node:main',
            'replay = maglev_sim_ros.tools.replay:main',
            'analyze = maglev_sim_ros.tools.analyze:main',
        ],
    },
)
