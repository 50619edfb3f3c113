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
    description='Transport port (rclpy and Cyclone DDS adapters), message types, shared I/O and seeds.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'eyehand_record = eyehand_common.record:main',
            'eyehand_replay = eyehand_common.replay:main',
        ],
    },
)
