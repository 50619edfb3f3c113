from setuptools import find_packages, setup

package_name = 'eyehand_experiments'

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
    description='Experiments: the learners on the simulated robot, judged by ground truth. Foveation and eye-arm data collection (geometric, fast sensor, rendered, learned gaze), training with collection and refinement, evaluation, graspability, and the combined experiment driver eval_combined.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'collect_foveation = eyehand_experiments.collect_foveation:main',
            'train_foveation = eyehand_experiments.foveation_training:main',
            'eval_foveation = eyehand_experiments.foveation_evaluation:main',
            'collect_grasp = eyehand_experiments.collect_grasp:main',
            'train_grasp = eyehand_experiments.grasp_training:main',
            'eval_grasp = eyehand_experiments.grasp_evaluation:main',
            'eval_combined = eyehand_experiments.combined:main',
            'eyehand_results = eyehand_experiments.results:main',
            'eyehand_report = eyehand_experiments.report:main',
        ],
    },
)
