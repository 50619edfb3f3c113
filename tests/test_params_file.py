"""Every node takes its parameters from a ROS 2 parameters file (``--ros-args --params-file``), as ``ros2 run`` and
launch files pass it, and each node's parameter table is its core step's and replay_step's defaults."""
import inspect

import pytest


def _params_file(tmp_path, node_name, values):
    lines = [f'{node_name}:', '  ros__parameters:'] + [f'    {k}: {v!r}' if isinstance(v, str) else f'    {k}: {v}'
                                                      for k, v in values.items()]
    path = tmp_path / f'{node_name}.yaml'
    path.write_text('\n'.join(lines) + '\n')
    return ['--ros-args', '--params-file', str(path)]


def test_foveation_node_reads_a_params_file(ros, models, tmp_path):
    from eyehand_foveation.node import FoveationNode
    fov_path, _ = models
    node = FoveationNode(cli_args=_params_file(tmp_path, 'foveation_node', {
        'model_path': str(fov_path), 'max_saccades': 7, 'centre_region': 0.004, 'goal_wall_timeout_s': 33.0}))
    try:
        assert node.param('max_saccades') == 7 and node.step.max_saccades == 7
        assert node.step.centre_region == 0.004 and node.param('goal_wall_timeout_s') == 33.0
    finally:
        node.destroy_node()


def test_grasp_node_reads_a_params_file(ros, models, tmp_path):
    from eyehand_grasp.grasp_node import GraspNode
    _, grasp_path = models
    node = GraspNode(cli_args=_params_file(tmp_path, 'grasp_node', {
        'model_path': str(grasp_path), 'gripper_close_s': 1.5, 'attempt_wall_timeout_s': 45.0}))
    try:
        assert node.step.gripper_close_s == 1.5 and node.param('attempt_wall_timeout_s') == 45.0
    finally:
        node.destroy_node()


def test_sim_node_reads_a_params_file(ros, tmp_path):
    from eyehand_sim.sim_node import SimNode
    node = SimNode(cli_args=_params_file(tmp_path, 'sim_node', {
        'robot_seed': 'ideal', 'image_rate_hz': 5.0, 'num_objects': 2, 'seed': 11}))
    try:
        assert node.param('image_rate_hz') == 5.0 and node.num_objects == 2 and node.seed == 11
    finally:
        node.destroy_node()


@pytest.mark.parametrize('module, step_class', [('eyehand_foveation.node', 'FoveationStep'),
                                                ('eyehand_grasp.grasp_node', 'GraspSequence')])
def test_the_parameter_table_is_the_steps_and_replays_defaults(module, step_class):
    import importlib
    from eyehand_common.params import step_keywords
    mod = importlib.import_module(module)
    signature = inspect.signature(getattr(mod, step_class))
    for p in mod.PARAMETERS:
        if p.step:
            assert p.name in signature.parameters, p.name
            default = signature.parameters[p.name].default
            assert default == p.default or (p.name == 'model_path' and default is None), p.name
    with pytest.raises(TypeError, match='unknown parameter'):
        step_keywords(mod.PARAMETERS, {'no_such_parameter': 1})
    with pytest.raises(TypeError, match='unknown parameter'):
        step_keywords(mod.PARAMETERS, {'bag_path': 'x'})     # the node's, not the step's
