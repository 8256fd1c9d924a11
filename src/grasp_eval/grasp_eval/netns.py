"""Test hosts on one machine: network namespaces on one bridge, for multi-machine tests.

`TestHosts(3)` makes three "hosts" with their own network stacks, 10.77.0.1 (host 0), .2,
.3, all on one Ethernet bridge, so DDS traffic between them crosses real (virtual)
interfaces exactly as between machines. Everything lives inside one
``unshare --user --map-root-user --net --mount --pid`` sandbox (no real root needed where
user namespaces are allowed; as root without them, the same without ``--user``):

- host 0 is the sandbox's own network namespace and holds the bridge ``br0``;
- hosts 1.. are network namespaces bound to files on a tmpfs that only the sandbox's
  mount namespace sees, each joined to the bridge by a veth pair;
- the sandbox's first process (the "holder") is the init of a PID namespace and waits on
  a pipe from us: when we close it, or die, the holder exits and the kernel kills every
  process started in the hosts and frees the namespaces. Nothing is left on the machine's
  own network, and names never collide between parallel runs.

Run something in host i: ``hosts.popen(i, [...])`` (or ``hosts.argv(i, [...])``).
"""
from __future__ import annotations

import os
import select
import shutil
import subprocess
import tempfile
import time
from pathlib import Path
from typing import Any

# Runs as the sandbox's init. $1: tmpfs directory for the namespace files; $2: number of
# hosts; $3: the first three octets. Prints "ready" and waits for EOF on stdin.
_HOLDER = r"""
set -eu
dir=$1; n=$2; net=$3
mount -t tmpfs -o size=1m grasp_eval_netns "$dir"
ip link set lo up
ip link add br0 type bridge
ip addr add "$net.1/24" dev br0
ip link set br0 up
i=1
while [ "$i" -lt "$n" ]; do
  touch "$dir/h$i"
  unshare --net="$dir/h$i" true
  ip link add "veth$i" type veth peer name eth0 netns "$dir/h$i"
  ip link set "veth$i" master br0 up
  nsenter --net="$dir/h$i" sh -c "ip link set lo up && ip addr add $net.$((i + 1))/24 dev eth0 && ip link set eth0 up"
  i=$((i + 1))
done
echo ready
exec cat >/dev/null
"""


class HostsUnavailable(RuntimeError):
    """This machine cannot make network namespaces (no user namespaces and no CAP_NET_ADMIN)."""


class TestHosts:
    """N network-namespace hosts on one bridge; use as a context manager."""

    __test__ = False  # not a pytest test class despite the name

    def __init__(self, n_hosts: int = 3, net: str = "10.77.0") -> None:
        if not 1 <= n_hosts <= 250:
            raise ValueError("between 1 and 250 hosts")
        self.n_hosts, self.net = n_hosts, net
        self.addresses = [f"{net}.{i + 1}" for i in range(n_hosts)]
        self._dir: Path | None = None
        self._holder: subprocess.Popen | None = None
        self._holder_pid = 0  # the holder's pid on this machine (it is pid 1 inside)
        self._user_ns = True

    # -- lifetime ----------------------------------------------------------------------
    def __enter__(self) -> "TestHosts":
        missing = [t for t in ("unshare", "nsenter", "ip") if shutil.which(t) is None]
        if missing:
            raise HostsUnavailable(f"missing tools: {', '.join(missing)}")
        self._dir = Path(tempfile.mkdtemp(prefix="grasp_eval_netns_"))
        errors = []
        for user_ns in (True, False):
            if not user_ns and os.geteuid() != 0:
                break
            try:
                self._start(user_ns)
                return self
            except HostsUnavailable as exc:
                errors.append(str(exc))
        self._cleanup_dir()
        raise HostsUnavailable("cannot create network namespaces here: " + "; ".join(errors))

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def _start(self, user_ns: bool) -> None:
        sandbox = ["unshare", *(["--user", "--map-root-user"] if user_ns else []),
                   "--net", "--mount", "--pid", "--fork", "--kill-child", "--mount-proc"]
        self._user_ns = user_ns
        proc = subprocess.Popen([*sandbox, "sh", "-c", _HOLDER, "holder", str(self._dir),
                                 str(self.n_hosts), self.net],
                                stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        ready, _, _ = select.select([proc.stdout], [], [], 20.0)
        line = proc.stdout.readline() if ready else b""
        if line.strip() != b"ready":
            proc.kill()
            _, err = proc.communicate(timeout=10)
            raise HostsUnavailable(f"{' '.join(sandbox[:3 if user_ns else 1])}: "
                                   f"{err.decode(errors='replace').strip() or 'no answer'}")
        self._holder = proc
        self._holder_pid = self._find_holder(proc.pid)

    @staticmethod
    def _find_holder(unshare_pid: int, timeout_s: float = 5.0) -> int:
        """unshare --fork runs the holder as its child; that child's pid is what nsenter needs."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            try:
                kids = Path(f"/proc/{unshare_pid}/task/{unshare_pid}/children").read_text().split()
            except OSError:
                kids = []
            if kids:
                return int(kids[0])
            time.sleep(0.05)
        raise HostsUnavailable("the namespace holder process did not appear")

    def close(self) -> None:
        """Tear everything down: the holder exits, the kernel ends every process inside."""
        if self._holder is not None:
            try:
                self._holder.stdin.close()
                self._holder.wait(timeout=10)
            except (OSError, subprocess.TimeoutExpired):
                self._holder.kill()
                self._holder.wait()
            self._holder.stdout.close()
            self._holder.stderr.close()
            self._holder = None
        self._cleanup_dir()

    def _cleanup_dir(self) -> None:
        if self._dir is not None:
            shutil.rmtree(self._dir, ignore_errors=True)  # empty: the tmpfs was the sandbox's own
            self._dir = None

    # -- running things in a host ---------------------------------------------------------
    def argv(self, host: int, cmd: list[str], cwd: str | Path | None = None) -> list[str]:
        """The command line that runs `cmd` in host `host` (0 = the one with the bridge).

        Entering the sandbox's mount namespace resets the working directory, so it is given
        again explicitly (default: ours)."""
        if self._holder is None:
            raise RuntimeError("TestHosts is not open")
        if not 0 <= host < self.n_hosts:
            raise ValueError(f"no host {host}")
        enter = ["nsenter", "-t", str(self._holder_pid), *(["--user", "--preserve-credentials"]
                                                          if self._user_ns else []),
                 "--mount", "--net", "--pid", f"--wd={Path(cwd or os.getcwd()).resolve()}", "--"]
        if host:
            enter += ["nsenter", f"--net={self._dir}/h{host}", "--"]
        return [*enter, *cmd]

    def popen(self, host: int, cmd: list[str], **kwargs: Any) -> subprocess.Popen:
        """Start `cmd` in `host`, in a session of its own; signal it with `send_signal`."""
        kwargs.setdefault("start_new_session", True)
        return subprocess.Popen(self.argv(host, cmd, kwargs.pop("cwd", None)), **kwargs)

    @staticmethod
    def send_signal(proc: subprocess.Popen, signum: int) -> None:
        """Signal the command that `popen` started, not the nsenter in front of it.

        nsenter forks to enter the PID namespace and then exits as its child did, so the
        command's own exit code (e.g. after a clean SIGTERM stop) is what `proc` returns."""
        try:
            kids = Path(f"/proc/{proc.pid}/task/{proc.pid}/children").read_text().split()
        except OSError:
            kids = []
        for pid in kids:
            try:
                os.kill(int(pid), signum)
            except ProcessLookupError:
                pass

    def run(self, host: int, cmd: list[str], **kwargs: Any) -> subprocess.CompletedProcess:
        return subprocess.run(self.argv(host, cmd, kwargs.pop("cwd", None)), **kwargs)
