"""The learners are told nothing (DESIGN.md section 2, issue 11 item 2).

No module of eyehand_foveation or eyehand_grasp imports the simulator (eyehand_sim) or the experiment harness
(eyehand_experiments), at the top or inside a function, by ``import``, ``from ... import`` or ``importlib`` /
``__import__`` of a literal name, and none names a camera or robot model, wherever it would come from, with
no exception: the saccade loop's efference copy is the controller's intent (the centre of the input images),
not the nominal head model.

The modules of the project import one another without a circle (issue 11 item 6: collection <-> rendered <->
saccade), checked on the import statements themselves and by importing every learner and harness module alone in
a fresh interpreter.
"""
import ast
import subprocess
import sys
import textwrap

import pytest

from conftest import SRC

LEARNERS = ('eyehand_foveation', 'eyehand_grasp')
FORBIDDEN_PACKAGES = ('eyehand_sim', 'eyehand_experiments')
# the simulator's camera and robot models, its true robot and world, the harness's sensor: by name, whatever the module
MODEL_NAMES = ('camera_model', 'robot_model', 'StereoHead', 'EyeCalibration', 'HeadGeometry', 'forward_kinematics',
               'inverse_kinematics', 'inverse_kinematics_down', 'TrueRobot', 'FastSensor', 'World', 'true_robot',
               'fast_sensor', 'world', 'renderer')


def _literal(node):
    return node.value if isinstance(node, ast.Constant) and isinstance(node.value, str) else None


def imports(tree):
    """(line, module, names) of every import in a module: statements anywhere in it, and
    importlib.import_module / __import__ of a literal name."""
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield node.lineno, a.name, ()
        elif isinstance(node, ast.ImportFrom):
            yield node.lineno, '.' * node.level + (node.module or ''), tuple(a.name for a in node.names)
        elif isinstance(node, ast.Call) and node.args and _literal(node.args[0]):
            f = node.func
            name = f.attr if isinstance(f, ast.Attribute) else f.id if isinstance(f, ast.Name) else ''
            if name in ('import_module', '__import__'):
                yield node.lineno, _literal(node.args[0]), ()


def violations(src):
    """Every import of the simulator or the harness, and every camera/robot model name, in the learners under ``src``."""
    found = []
    for package in LEARNERS:
        for path in sorted((src / package / package).rglob('*.py')):
            rel = f'{package}/{path.relative_to(src / package / package)}'
            for line, module, names in imports(ast.parse(path.read_text(), str(path))):
                top = module.split('.')[0]
                if top in FORBIDDEN_PACKAGES:
                    found.append(f'{rel}:{line}: imports {module}')
                for part in module.split('.')[1:] + list(names):
                    if part in MODEL_NAMES:
                        found.append(f'{rel}:{line}: imports {part} (from {module or "."})')
    return found


def test_no_learner_module_imports_the_simulator_the_harness_or_a_model_of_the_robot():
    found = violations(SRC)
    assert not found, 'the learners are told nothing:\n' + '\n'.join(found)


def test_the_rule_sees_every_kind_of_import(tmp_path):
    package = tmp_path / 'eyehand_grasp' / 'eyehand_grasp'
    package.mkdir(parents=True)
    foveation = tmp_path / 'eyehand_foveation' / 'eyehand_foveation'
    foveation.mkdir(parents=True)
    (foveation / 'saccade.py').write_text('import numpy\nfrom .geometry import HeadGeometry\n')   # no exception
    (package / 'bad.py').write_text(textwrap.dedent('''\
        import importlib
        import eyehand_sim.world
        from eyehand_experiments import grasp_collection

        def later():
            from eyehand_sim import config
            importlib.import_module('eyehand_sim.true_robot')
            __import__('eyehand_experiments')

        def named():
            from eyehand_description.somewhere import StereoHead
            from .geometry import HeadGeometry
        '''))
    (package / 'good.py').write_text('import numpy\nfrom eyehand_description import config, joints\n')
    found = violations(tmp_path)
    assert found[0] == 'eyehand_foveation/saccade.py:2: imports HeadGeometry (from .geometry)', found
    assert all(f.startswith('eyehand_grasp/bad.py:') for f in found[1:]), found
    assert sorted({int(f.split(':')[1]) for f in found[1:]}) == [2, 3, 6, 7, 8, 11, 12], found


def module_graph():
    """module -> the project modules it imports (anywhere in it), over every Python package of the workspace."""
    modules = {}
    for init in SRC.glob('*/*/__init__.py'):
        root = init.parent
        for path in root.rglob('*.py'):
            name = '.'.join((root.name,) + path.relative_to(root).with_suffix('').parts)
            modules[name.removesuffix('.__init__')] = path
    graph = {}
    for name, path in modules.items():
        package = name.rsplit('.', 1)[0] if path.name != '__init__.py' else name
        deps = set()
        for _, module, names in imports(ast.parse(path.read_text(), str(path))):
            if module.startswith('.'):
                level = len(module) - len(module.lstrip('.'))
                base = package.rsplit('.', level - 1)[0] if level > 1 else package
                module = base + ('.' + module.lstrip('.') if module.lstrip('.') else '')
            for candidate in [module] + [f'{module}.{n}' for n in names]:
                if candidate in modules and candidate != name:
                    deps.add(candidate)
        graph[name] = deps
    return graph


def cycles(graph):
    """The strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                out.append(sorted(component))
    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_no_import_circle_among_the_project_modules():
    graph = module_graph()
    assert 'eyehand_foveation.saccade' in graph and 'eyehand_experiments.foveation_rendered' in graph
    assert cycles(graph) == []


def test_the_circle_check_finds_one():
    assert cycles({'a': {'b'}, 'b': {'c'}, 'c': {'a'}, 'd': {'a'}}) == [['a', 'b', 'c']]


@pytest.mark.parametrize('module', ['eyehand_foveation.saccade', 'eyehand_foveation.node', 'eyehand_foveation.salience',
                                    'eyehand_foveation.vergence', 'eyehand_foveation.reidentification',
                                    'eyehand_experiments.foveation_collection', 'eyehand_experiments.foveation_rendered',
                                    'eyehand_experiments.foveation_evaluation', 'eyehand_grasp.grasp_node',
                                    'eyehand_experiments.grasp_collection'])
def test_each_module_imports_alone_and_brings_no_simulator_to_a_learner(module):
    code = (f'import sys, {module}; '
            'print(",".join(sorted({m.split(".")[0] for m in sys.modules if m.startswith("eyehand_")})))')
    proc = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    loaded = set(proc.stdout.strip().split(','))
    if module.split('.')[0] in LEARNERS:
        assert not loaded & set(FORBIDDEN_PACKAGES), f'{module} loads {sorted(loaded & set(FORBIDDEN_PACKAGES))}'
