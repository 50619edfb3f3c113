from setuptools import find_packages, setup

package_name = 'eyehand_bench'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='eyehand developers',
    maintainer_email='eyehand@example.org',
    description='The eyehand benchmark suite: every figure a ratio against an anchor measured side by side in the same run (transport against bare rclpy, the real nodes\' image-to-command latency, sim_node against its raw loops, the learners against scikit-learn, scaling), with plots and a ratio table.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'eyehand_bench = eyehand_bench.cli:main',
        ],
    },
)
