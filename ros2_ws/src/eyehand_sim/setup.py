from setuptools import find_packages, setup

package_name = 'eyehand_sim'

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
    description='PyBullet world of the eye-hand setup: arm, gripper, pan-tilt stereo head, objects; robot and camera models; sim_node (rclpy), the clock of the graph.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'sim_node = eyehand_sim.sim_node:main',
        ],
    },
)
