from setuptools import find_packages, setup

package_name = 'eyehand_foveation'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    package_data={package_name: ['*.xml', '*.msg', 'data/*', 'urdf/*']},
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='eyehand developers',
    maintainer_email='eyehand@example.org',
    description='Teacher-free foveation controller: vision, RProp MLP, data collection, training, evaluation, foveation_node (rclpy).',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'foveation_node = eyehand_foveation.node:main',
        ],
        'eyehand.replay_steps': [
            'foveation = eyehand_foveation.node:replay_step',
        ],
    },
)
