"""Where a result came from: the ``provenance`` block of every evaluation JSON.

    summary['provenance'] = provenance(argv, prog='eval_grasp', robot_seed=0, train_seed=0, test_seed=0)

It records the command line, the seeds, the code version (``git describe
--always --dirty --tags`` of the checkout the code runs from, ``'unknown'``
outside one), the wall time (from the process's start to the call) and a few
facts about the host. ``eyehand_results`` reads it back to say, beside each
number, which command made it, under which conditions and when. Nothing here
can fail the command that calls it: what cannot be found is ``'unknown'``.
"""
import datetime
import operator
import os
import platform
import shlex
import subprocess
import sys
import time
from pathlib import Path

FORMAT = 1
_IMPORTED = time.time()   # the fallback start where /proc cannot tell the process's own
_GIT_TIMEOUT_S = 10.0


def _utc(t):
    return datetime.datetime.fromtimestamp(t, datetime.timezone.utc).isoformat(timespec='seconds')


def process_start_time():
    """The calling process's start (seconds since the epoch), from /proc; the import of this module elsewhere."""
    try:
        with open('/proc/self/stat') as f:
            fields = f.read().rsplit(')', 1)[1].split()
        started_ticks = int(fields[19])   # field 22 of stat(5); the split starts at field 3
        with open('/proc/stat') as f:
            boot = next(int(line.split()[1]) for line in f if line.startswith('btime '))
        return boot + started_ticks / os.sysconf('SC_CLK_TCK')
    except (OSError, ValueError, IndexError, StopIteration):
        return _IMPORTED


def code_version(path=None):
    """``git describe --always --dirty --tags`` of the eyehand checkout holding ``path`` (default: this
    file), or 'unknown' when it is not in one (an installed copy, no git, a git error)."""
    here = Path(path or __file__).resolve()
    where = here if here.is_dir() else here.parent

    def git(*args):
        out = subprocess.run(['git', '-C', str(where), *args], capture_output=True, text=True,
                             timeout=_GIT_TIMEOUT_S, check=True)
        return out.stdout.strip()

    try:
        top = Path(git('rev-parse', '--show-toplevel')).resolve()
        if not (top / 'ros2_ws' / 'src' / 'eyehand_common').is_dir():
            return 'unknown'   # some other repository that happens to hold an installed copy
        return git('describe', '--always', '--dirty', '--tags') or 'unknown'
    except (OSError, subprocess.SubprocessError, ValueError):
        return 'unknown'


def _seed(value):
    """A seed as JSON: an int stays one (numpy's too), '7' becomes 7, anything else ('ideal') a string."""
    if value is None or isinstance(value, bool):
        return value
    try:
        return operator.index(value)
    except TypeError:
        pass
    text = str(value)
    return int(text) if text.isdigit() else text


def _parent_command():
    """The parent process's command line (e.g. ``bash scripts/run_graph.sh --trials 100``), or None."""
    try:
        with open(f'/proc/{os.getppid()}/cmdline', 'rb') as f:
            parts = [p.decode(errors='replace') for p in f.read().split(b'\0') if p]
        return parts or None
    except OSError:
        return None


def command_line(argv=None, prog=None):
    """The command as a user would type it: ``prog`` (default: the name of the running script) followed by
    ``argv`` (default: ``sys.argv[1:]``)."""
    running = os.path.basename(sys.argv[0]) if sys.argv and sys.argv[0] else 'python'
    args = list(sys.argv[1:]) if argv is None else [str(a) for a in argv]
    return [prog or running] + args


# what the process runs is the code as it was when it started (a long evaluation outlives a commit or two)
CODE_VERSION_AT_START = code_version()


def provenance(argv=None, *, prog=None, started=None, **seeds):
    """The provenance block: a JSON-ready dict.

    ``argv`` are the command's arguments without the program name (None: this process's ``sys.argv``);
    ``prog`` the program's name (default: the running script's); ``started`` when the work began (seconds
    since the epoch; default: the process's start); ``seeds`` the robot and evaluation seeds by name
    (``robot_seed=0, eval_seed=21``)."""
    end = time.time()
    start = process_start_time() if started is None else float(started)
    command = command_line(argv, prog)
    try:
        usable = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        usable = os.cpu_count()
    try:
        load = [round(x, 2) for x in os.getloadavg()]
    except (AttributeError, OSError):
        load = None
    try:
        import resource
        cpu = sum(getattr(resource.getrusage(who), f) for who in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN)
                  for f in ('ru_utime', 'ru_stime'))
    except (ImportError, OSError):
        cpu = None
    parent = _parent_command()
    return {
        'format': FORMAT,
        'command': shlex.join(command),
        'argv': command,
        'parent_command': shlex.join(parent) if parent else None,
        'cwd': os.getcwd(),
        'seeds': {name: _seed(value) for name, value in seeds.items()},
        'code_version': CODE_VERSION_AT_START,
        'start_utc': _utc(start),
        'end_utc': _utc(end),
        'wall_seconds': round(end - start, 3),
        'cpu_seconds': None if cpu is None else round(cpu, 3),
        'host': {'name': platform.node() or 'unknown', 'cpu_count': os.cpu_count(), 'cpus_usable': usable,
                 'load_average': load, 'system': f'{platform.system()} {platform.release()} {platform.machine()}',
                 'python': platform.python_version()},
    }
