from setuptools import find_packages, setup

package_name = 'eyehand_common'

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
    description='What the eyehand nodes share: the interface contract (every topic with its message type and QoS), the rclpy node base with checked parameters, images to numpy, rosbag2 recording (eyehand_record) and offline replay (eyehand_replay), model files and seeds.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'eyehand_record = eyehand_common.record:main',
            'eyehand_replay = eyehand_common.replay:main',
        ],
    },
)
