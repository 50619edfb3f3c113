from setuptools import find_packages, setup

package_name = 'eyehand_description'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/urdf', ['eyehand_description/urdf/eyehand_arm.urdf',
                                             'eyehand_description/urdf/eyehand_head.urdf']),
    ],
    package_data={package_name: ['urdf/*']},
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='eyehand developers',
    maintainer_email='eyehand@example.org',
    description='The nominal robot of the eye-hand setup, what the simulator and the learners may both know: joint names and limits, nominal geometry, image size, colours, table and reach rectangles (config), and the URDFs of the arm and the pan-tilt head written from it.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
)
