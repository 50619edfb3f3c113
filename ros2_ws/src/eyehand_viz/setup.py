from setuptools import find_packages, setup

package_name = 'eyehand_viz'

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
    description='The eyehand graph (or a recorded bag) over the Foxglove WebSocket protocol (foxglove-sdk): stereo images with annotations, a 3D scene with the robot from its URDF, gaze rays, ghost arms of the recalled postures, the trial table.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'eyehand_viz = eyehand_viz.viz_node:main',
        ],
    },
)
