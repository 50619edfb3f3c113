from setuptools import find_packages, setup

package_name = 'eyehand_grasp'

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
    description='Eye-arm model: abstract recurrent neural network (Neural Gas + mixture of PPCA), baselines, evaluation, grasp_node (rclpy) and the combined experiment driver eval_combined.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'grasp_node = eyehand_grasp.grasp_node:main',
        ],
        'eyehand.replay_steps': [
            'grasp = eyehand_grasp.grasp_node:replay_step',
        ],
    },
)
