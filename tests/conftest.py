import os
import pathlib
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
SRC = ROOT / 'ros2_ws' / 'src'
AMENT_PYTHON_PACKAGES = ('eyehand_common', 'eyehand_description', 'eyehand_sim', 'eyehand_foveation', 'eyehand_grasp',
                         'eyehand_experiments', 'eyehand_viz', 'eyehand_bench')
VENV_BIN = pathlib.Path(sys.executable).parent

# One ROS domain per test session, away from the default domain 0 where a
# user's own graph (or a second test run) may be talking; discovery kept to
# this host unless a test (the network-namespace one) says otherwise.
os.environ.setdefault('ROS_DOMAIN_ID', str(1 + os.getpid() % 100))
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')


@pytest.fixture(scope='session')
def ros():
    """rclpy initialised once for the session's in-process client nodes."""
    import rclpy

    rclpy.init()
    yield rclpy
    rclpy.try_shutdown()


# enough for the eye-arm model to grasp most placements with the 40 mm gripper (eval_grasp --robot-seed ideal
# --gaze analytic --camera foveated --mode fast, 60 test patterns lifted in physics: 96.7% at 2400 patterns and
# 160 units, 90% at 1200 and 80), small enough to collect and fit in about two minutes
GRASP_PATTERNS = 2400
GRASP_UNITS = 160


@pytest.fixture(scope='session')
def models(tmp_path_factory):
    """A foveation controller and an eye-arm model small enough to train in the test (tens of seconds)."""
    from eyehand_experiments.foveation_collection import collect_geometric, make_geometry
    from eyehand_foveation.controller import FoveationController
    from eyehand_experiments.grasp_collection import collect_patterns
    from eyehand_experiments.grasp_training import train

    folder = tmp_path_factory.mktemp('graph_models')
    _, sv = make_geometry()
    s = collect_geometric(150000, seed=5, progress=False)
    fov = FoveationController(n_hidden=30, epochs=1000, random_state=0, vergence_geometry=sv).fit(s['X'], s['Y'])
    fov_path = fov.save(folder / 'foveation_controller.npz')
    data = collect_patterns(GRASP_PATTERNS, seed=5, mode='fast', camera='foveated', progress=False, jobs=None)
    grasp_path = train(data, units=GRASP_UNITS, components=3, min_variance=1e-4, seed=5, ng_steps_per_sample=20,
                       em_max_iter=100).save(folder / 'eye_arm_model.npz')
    return str(fov_path), str(grasp_path)
