"""The READMEs' commands exist as written. Every fenced code block (```bash, ```sh, plain ```) of README.md and
of each ros2_ws/src/*/README.md is read; each command in it that names one of the project's console scripts (the
console_scripts of ros2_ws/src/*/setup.py: bare, as .venv/bin/NAME or as `ros2 run PKG NAME`) or one of its
scripts (`bash scripts/X.sh`, `python scripts/X.py`) must name one that exists, and every --option on its line
must appear in that command's --help. Nothing is run but --help (once per command, in parallel); a command with
no --option is not run at all (the nodes have no --help: they would start)."""
import ast
import concurrent.futures
import functools
import os
import re
import shlex
import subprocess
import sys
from dataclasses import dataclass, field

from conftest import ROOT, SRC, VENV_BIN

SHELL_FENCES = {'', 'bash', 'sh', 'shell', 'console'}
FENCE = re.compile(r'^\s*(`{3,}|~{3,})\s*([^\s`]*)')
ENV_ASSIGNMENT = re.compile(r'^[A-Za-z_][A-Za-z0-9_]*=')
OPTION = re.compile(r'^[\[(]*(--[A-Za-z0-9][A-Za-z0-9_-]*)')
# a bare word in command position that is shaped like one of the project's commands: if it is not a console
# script, the README names a command that does not exist (an old or misspelt name)
PROJECT_SHAPED = re.compile(r'^(eyehand_\w+|(collect|train|eval|measure)_\w+|\w+_node)$')
SCRIPT = re.compile(r'^(\./)?scripts/[\w.-]+\.(sh|py)$')
PYTHON = re.compile(r'^(.*/)?python(3(\.\d+)?)?$')
VENV_COMMAND = re.compile(r'^(.*/)?\.venv/bin/([\w.-]+)$')
HELP_TIMEOUT_S = 60
HELP_OUTPUTS = {}   # help argv -> (exit code, output): each command's --help runs once per test session


def console_scripts():
    """{package: {console script names}} from each ros2_ws/src/*/setup.py's entry_points."""
    packages = {}
    for setup_py in sorted(SRC.glob('*/setup.py')):
        names = set()
        for node in ast.walk(ast.parse(setup_py.read_text(), str(setup_py))):
            if isinstance(node, ast.Dict):
                for key, value in zip(node.keys, node.values):
                    if isinstance(key, ast.Constant) and key.value == 'console_scripts':
                        names |= {e.value.split('=')[0].strip() for e in value.elts}
        packages[setup_py.parent.name] = names
    return packages


def readmes():
    return [ROOT / 'README.md'] + sorted(SRC.glob('*/README.md'))


def shell_lines(text):
    """(line number, command line) for each line of the shell code blocks, continuation lines joined."""
    fence, lines, pending, start = None, [], '', 0
    for number, line in enumerate(text.splitlines(), 1):
        match = FENCE.match(line)
        if fence is None:
            if match:
                fence = (match.group(1), match.group(2).lower() in SHELL_FENCES)
            continue
        if match and match.group(1)[0] == fence[0][0] and len(match.group(1)) >= len(fence[0]) and not match.group(2):
            fence, pending = None, ''
            continue
        if not fence[1]:
            continue
        if not pending:
            start = number
            line = re.sub(r'^\s*\$ ', '', line)
        if line.rstrip().endswith('\\'):
            pending += line.rstrip()[:-1] + ' '
            continue
        lines.append((start, pending + line))
        pending = ''
    return lines


def words_of(line):
    """The simple commands of a shell line, split at ; & ( ) and at a | between spaces (usage text's
    `fast|faithful` stays one word), comments dropped. A line that is not shell (prose in a plain block,
    with an odd quote) is split at white space."""
    lexer = shlex.shlex(line, posix=True, punctuation_chars=';&()')
    lexer.whitespace_split = True
    lexer.commenters = '#'
    try:
        tokens = list(lexer)
    except ValueError:
        tokens = line.split('#')[0].split()
    commands, current = [], []
    for token in tokens:
        if token in ('|', '||') or token and set(token) <= set(';&()'):
            commands.append(current)
            current = []
        else:
            current.append(token)
    return [c for c in commands + [current] if c]


def skip_prefix(words):
    """The index of the command word: past VAR=value assignments and nice / timeout / env / time / exec."""
    i = 0
    while i < len(words):
        w = words[i]
        if ENV_ASSIGNMENT.match(w):
            i += 1
        elif w in ('env', 'time', 'exec', 'command', 'nohup', 'sudo'):
            i += 1
            while i < len(words) and words[i].startswith('-'):
                i += 1
        elif w == 'nice':
            i += 1
            if i < len(words) and words[i] == '-n':
                i += 2
            elif i < len(words) and re.match(r'^-\d+$', words[i]):
                i += 1
        elif w == 'timeout':
            i += 1
            while i < len(words) and words[i].startswith('-'):
                i += 2 if words[i] in ('-s', '-k', '--signal', '--kill-after') else 1
            i += 1   # the duration
        else:
            return i
    return i


@dataclass
class Command:
    """One project command found in a README: what it names, how to ask it for --help, its --options."""
    readme: str
    line: int
    text: str
    key: str = ''
    help_argv: tuple = ()
    options: list = field(default_factory=list)
    problem: str = ''


def options_of(args):
    """The --options of an argument list; the ROS arguments after --ros-args (up to a lone --) are not
    the command's own."""
    options, in_ros_args = [], False
    for arg in args:
        if in_ros_args:
            in_ros_args = arg != '--'
            continue
        if arg == '--ros-args':
            in_ros_args = True
            continue
        if arg == '--':
            break
        match = OPTION.match(arg)
        if match and match.group(1) != '--help':
            options.append(match.group(1))
    return options


def find_command(words, scripts):
    """(help key, help argv, arguments, problem) of the project command these words run, or None."""
    owner = {name: pkg for pkg, names in scripts.items() for name in names}
    for j in range(len(words) - 3):   # ros2 run PKG NAME, also inside another command (docker run ... ros2 run)
        if words[j] == 'ros2' and words[j + 1] == 'run':
            pkg, name, args = words[j + 2], words[j + 3], words[j + 4:]
            shown = f'ros2 run {pkg} {name}'
            if pkg not in scripts:
                if pkg.startswith('eyehand_'):
                    return '', (), args, f'{shown}: no package {pkg} in ros2_ws/src'
                return None
            if name not in scripts[pkg]:
                where = f' ({owner[name]} has)' if name in owner else ''
                return '', (), args, f'{shown}: package {pkg} has no console script {name}{where}'
            return console_script(name, args)
    rest = words[skip_prefix(words):]
    if not rest:
        return None
    w = rest[0]
    if w in ('bash', 'sh') or PYTHON.match(w):
        if len(rest) < 2 or not SCRIPT.match(rest[1]):
            return None
        w, rest = rest[1], rest[1:]
    if SCRIPT.match(w):
        w = w.removeprefix('./')
        path = ROOT / w
        if not path.is_file():
            return '', (), rest[1:], f'{w}: no such script'
        runner = 'bash' if path.suffix == '.sh' else sys.executable
        return w, (runner, str(path), '--help'), rest[1:], ''
    venv = VENV_COMMAND.match(w)
    name = venv.group(2) if venv else w
    if name in owner:
        return console_script(name, rest[1:])
    if venv and not (VENV_BIN / name).exists():
        return '', (), rest[1:], f'{w}: no such command in .venv/bin (not a console script of ros2_ws/src/*/setup.py)'
    if '/' not in w and PROJECT_SHAPED.match(w):
        return '', (), rest[1:], f'{w}: no such console script in ros2_ws/src/*/setup.py'
    return None


def console_script(name, args):
    path = VENV_BIN / name
    if not path.exists():
        return name, (), args, f'{name}: a console script of setup.py but not installed ({path} missing: run ' \
                               'scripts/setup.sh)'
    return name, (str(path), '--help'), args, ''


def commands_in(readme, text, scripts):
    found = []
    for number, line in shell_lines(text):
        for words in words_of(line):
            hit = find_command(words, scripts)
            if hit is not None:
                key, help_argv, args, problem = hit
                found.append(Command(readme, number, ' '.join(words), key, help_argv, options_of(args), problem))
    return found


def run_help(argv):
    env = dict(os.environ, OMP_NUM_THREADS='1', OPENBLAS_NUM_THREADS='1', MPLBACKEND='Agg')
    try:
        done = subprocess.run(list(argv), cwd=ROOT, capture_output=True, text=True, timeout=HELP_TIMEOUT_S,
                              stdin=subprocess.DEVNULL, env=env)
    except subprocess.TimeoutExpired:
        return None, f'did not answer --help within {HELP_TIMEOUT_S} s'
    return done.returncode, done.stdout + done.stderr


def check(sources, scripts=None):
    """(problems, commands) for [(readme name, text)]: each problem 'README:LINE: what is wrong'."""
    scripts = console_scripts() if scripts is None else scripts
    commands = [c for readme, text in sources for c in commands_in(readme, text, scripts)]
    wanted = {c.help_argv for c in commands if c.options and not c.problem} - HELP_OUTPUTS.keys()
    with concurrent.futures.ThreadPoolExecutor(max_workers=4) as pool:
        HELP_OUTPUTS.update(zip(wanted, pool.map(run_help, wanted)))
    problems = []
    for c in commands:
        if c.problem:
            problems.append((c.readme, c.line, c.problem))
            continue
        if not c.options:
            continue
        rc, output = HELP_OUTPUTS[c.help_argv]
        if rc != 0:
            problems.append((c.readme, c.line, f'{c.key} --help failed (exit {rc}): {output.strip()[-300:]}'))
            continue
        for option in c.options:
            if not re.search(r'(?<![\w-])' + re.escape(option) + r'(?![\w-])', output):
                problems.append((c.readme, c.line, f'{c.key}: no option {option} in `{c.key} --help`'))
    return problems, commands


def readme_sources():
    return [(str(path.relative_to(ROOT)), path.read_text()) for path in readmes()]


@functools.lru_cache(maxsize=1)
def readme_problems():
    return check(readme_sources())


def show(problems):
    return '\n'.join(f'{readme}:{line}: {what}' for readme, line, what in problems)


def test_every_readme_command_exists_with_its_options():
    problems, commands = readme_problems()
    assert commands, 'no project command found in any README: the finder is broken'
    assert not problems, f'{len(problems)} README command(s) name something that does not exist:\n{show(problems)}'


SYNTHETIC = '''# a package

Some prose with `eval_grasp --not-checked-inline` in it.

```bash
eval_grasp --train-seed 0 --no-such-option 3        # a bogus option
.venv/bin/train_foveation --seed 0 \\
    --epochs 10 --bogus-continued
ros2 run eyehand_grasp eval_combined --trials 10
ros2 run eyehand_sim sim_node --ros-args -p seed:=3 -p gui:=false
ROS_DOMAIN_ID=41 nice -n 10 .venv/bin/eyehand_nosuch --x
cd ros2_ws && colcon build --symlink-install && eyehand_no_such_command --out docs/results.md
bash scripts/run_graph.sh --trials 2 --view --no-such-graph-option | tee log.txt || eval_grasp --mode fast|faithful
.venv/bin/python scripts/no_such_script.py --robots 6
python scripts/measure_ik_heights.py --robots 6
```

```python
eval_grasp --ignored-in-a-python-block
```

```
eyehand_report --out runs/report runs/fov.json
```
'''


def test_a_readme_naming_what_does_not_exist_is_caught():
    problems, commands = check([('pkg/README.md', SYNTHETIC)])
    got = {(line, what) for _, line, what in problems}
    expected = {
        (6, 'eval_grasp: no option --no-such-option in `eval_grasp --help`'),
        (7, 'train_foveation: no option --bogus-continued in `train_foveation --help`'),
        (9, 'ros2 run eyehand_grasp eval_combined: package eyehand_grasp has no console script eval_combined '
            '(eyehand_experiments has)'),
        (11, '.venv/bin/eyehand_nosuch: no such command in .venv/bin (not a console script of '
             'ros2_ws/src/*/setup.py)'),
        (12, 'eyehand_no_such_command: no such console script in ros2_ws/src/*/setup.py'),
        (13, 'scripts/run_graph.sh: no option --no-such-graph-option in `scripts/run_graph.sh --help`'),
        (14, 'scripts/no_such_script.py: no such script'),
    }
    assert got == expected, show(problems)
    assert show(problems).startswith('pkg/README.md:6: eval_grasp: no option --no-such-option')
    # the good options on the same lines, the ROS arguments and the plain block's command are not reported
    found = {(c.line, c.key): c.options for c in commands}
    assert found[(6, 'eval_grasp')] == ['--train-seed', '--no-such-option']
    assert found[(7, 'train_foveation')] == ['--seed', '--epochs', '--bogus-continued']
    assert found[(10, 'sim_node')] == []
    assert found[(13, 'eval_grasp')] == ['--mode']   # after a pipe, and `fast|faithful` is no pipe
    assert found[(15, 'scripts/measure_ik_heights.py')] == ['--robots']
    assert found[(23, 'eyehand_report')] == ['--out']
    assert not any(c.line in (3, 19) for c in commands)


def test_a_console_script_of_another_setup_py_is_found_and_checked():
    """The names come from setup.py, not from a list here: a package's new command is checked at once."""
    scripts = console_scripts()
    assert 'eval_combined' in scripts['eyehand_experiments'] and 'sim_node' in scripts['eyehand_sim']
    scripts = dict(scripts, eyehand_experiments=scripts['eyehand_experiments'] | {'eyehand_not_installed'})
    problems, _ = check([('README.md', '```sh\neyehand_not_installed --out docs/results.md\n```\n')], scripts)
    assert problems == [('README.md', 2, 'eyehand_not_installed: a console script of setup.py but not installed ('
                         f'{VENV_BIN / "eyehand_not_installed"} missing: run scripts/setup.sh)')]
