"""Network namespaces joined by a bridge, standing in for separate hosts (needs root and iproute2).

``Subnet(tag, hosts)`` makes one namespace per host plus a hub namespace holding a bridge; each host gets
``eth0`` (one end of a veth pair whose other end is a bridge port in the hub), an address in a private
/24, ``lo`` up and a 224.0.0.0/4 route on ``eth0`` so multicast discovery goes out on the wire. Nothing
is added to the caller's own namespace: the links are created directly inside the new namespaces, so the
interface names need not be unique, only the namespace names (``eh-<tag>-<pid>-<host>``).
:meth:`close` deletes every namespace it made (the veths go with them), and :func:`sweep` removes those of
earlier runs whose process is gone.
"""
import json
import os
import re
import shutil
import subprocess

PREFIX = 'eh-'
SUBNET = '10.213.7'          # private /24; the namespaces are isolated, so concurrent runs may reuse it
HUB_ADDRESS = f'{SUBNET}.1'  # the bridge's own address (unused by DDS, handy for ping)


class NetnsError(RuntimeError):
    """iproute2 missing, not root, or an ``ip`` command failed."""


def ip(*args, check=True):
    """Run ``ip args...``; NetnsError with ip's own message when it fails."""
    if shutil.which('ip') is None:
        raise NetnsError('the ip command (iproute2) is not installed: apt-get install iproute2')
    proc = subprocess.run(['ip', *args], capture_output=True, text=True)
    if check and proc.returncode != 0:
        raise NetnsError(f'ip {" ".join(args)}: {proc.stderr.strip() or proc.stdout.strip()}')
    return proc.stdout


def require():
    """NetnsError saying what is missing when network namespaces cannot be made here."""
    if shutil.which('ip') is None:
        raise NetnsError('the ip command (iproute2) is not installed: apt-get install iproute2')
    if os.geteuid() != 0:
        raise NetnsError(f'network namespaces need root (running as uid {os.geteuid()})')


def sweep(tag):
    """Delete namespaces ``eh-<tag>-<pid>-*`` left by earlier runs whose process no longer exists."""
    pattern = re.compile(rf'^{re.escape(PREFIX + tag)}-(\d+)-')
    for line in ip('netns', 'list').splitlines():
        name = line.split()[0] if line.split() else ''
        m = pattern.match(name)
        if m and not os.path.exists(f'/proc/{m.group(1)}'):
            ip('netns', 'del', name, check=False)


class Subnet:
    """Hosts ``hosts`` (names) in their own namespaces on one bridged /24."""

    def __init__(self, tag, hosts):
        require()
        sweep(tag)
        self.base = f'{PREFIX}{tag}-{os.getpid()}'
        self.hub = f'{self.base}-hub'
        self.namespaces = {h: f'{self.base}-{h}' for h in hosts}
        self.addresses = {h: f'{SUBNET}.{10 + i}' for i, h in enumerate(hosts)}
        self.ports = {h: f'p{i}' for i, h in enumerate(hosts)}   # the hub's end of each veth
        self.made = []
        try:
            self._build()
        except BaseException:
            self.close()
            raise

    def _build(self):
        ip('netns', 'add', self.hub)
        self.made.append(self.hub)
        hub = ['-n', self.hub]
        ip(*hub, 'link', 'set', 'lo', 'up')
        ip(*hub, 'link', 'add', 'br0', 'type', 'bridge')
        # no IGMP snooping: with no querier on the bridge, multicast must simply flood to every port
        ip(*hub, 'link', 'set', 'br0', 'type', 'bridge', 'mcast_snooping', '0')
        ip(*hub, 'addr', 'add', f'{HUB_ADDRESS}/24', 'dev', 'br0')
        ip(*hub, 'link', 'set', 'br0', 'up')
        for host, ns in self.namespaces.items():
            ip('netns', 'add', ns)
            self.made.append(ns)
            port = self.ports[host]
            ip('link', 'add', 'eth0', 'netns', ns, 'type', 'veth', 'peer', 'name', port, 'netns', self.hub)
            ip(*hub, 'link', 'set', port, 'master', 'br0')
            ip(*hub, 'link', 'set', port, 'up')
            there = ['-n', ns]
            ip(*there, 'link', 'set', 'lo', 'up')
            ip(*there, 'addr', 'add', f'{self.addresses[host]}/24', 'dev', 'eth0')
            ip(*there, 'link', 'set', 'eth0', 'up')
            ip(*there, 'route', 'add', '224.0.0.0/4', 'dev', 'eth0')

    def prefix(self, host):
        """argv prefix that runs a command inside ``host``'s namespace."""
        return ['ip', 'netns', 'exec', self.namespaces[host]]

    def counters(self, host):
        """{'rx_bytes', 'tx_bytes', 'rx_packets', 'tx_packets'} of ``host``'s eth0."""
        out = ip('-n', self.namespaces[host], '-s', '-j', 'link', 'show', 'eth0')
        stats = json.loads(out)[0]['stats64']
        return {'rx_bytes': stats['rx']['bytes'], 'tx_bytes': stats['tx']['bytes'],
                'rx_packets': stats['rx']['packets'], 'tx_packets': stats['tx']['packets']}

    def close(self):
        """Delete every namespace made (their veths and the bridge go with them); returns the names
        that could not be deleted."""
        for ns in reversed(self.made):
            ip('netns', 'del', ns, check=False)
        existing = {line.split()[0] for line in ip('netns', 'list').splitlines() if line.split()}
        left = [ns for ns in self.made if ns in existing]
        self.made = left
        return left

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
