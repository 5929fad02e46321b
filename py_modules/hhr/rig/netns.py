"""A lab of hosts on one machine: network namespaces joined by veth pairs to a
bridge (in a namespace of its own), each with a multicast route for LCM and no
route anywhere else, so all traffic stays inside them. Needs root (CI is)."""
from __future__ import annotations

import os
import subprocess


def _ip(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    return subprocess.run(["ip", *args], capture_output=True, text=True, check=check)


def why_not() -> str | None:
    """Why a lab cannot be built here, or None."""
    if os.geteuid() != 0:
        return "network namespaces need root (CI runs as root)"
    probe = f"hhrprobe{os.getpid()}"
    r = _ip("netns", "add", probe, check=False)
    if r.returncode != 0:
        return f"cannot create a network namespace: {r.stderr.strip()}"
    _ip("netns", "del", probe, check=False)
    return None


class Lab:
    """hosts[i] gets 10.<net>.0.<i+1>/24 on eth0, a veth to bridge br0 in ns <tag>-lan."""

    def __init__(self, tag: str, hosts=("robot", "desk"), net: int = 77, solo: bool = False):
        """``solo``: also a host "solo" with no link at all, LCM on its loopback (as one
        laptop runs a rig, the multicast route on lo), for same-run baselines."""
        self.tag, self.hosts, self.net, self.solo = tag, tuple(hosts), net, solo
        self.lan = f"{tag}-lan"
        self.ns = {h: f"{tag}-{h}" for h in hosts}
        if solo:
            self.ns["solo"] = f"{tag}-solo"

    def addr(self, host: str) -> str:
        return f"10.{self.net}.0.{self.hosts.index(host) + 1}"

    def up(self) -> "Lab":
        _ip("netns", "add", self.lan)
        _ip("-n", self.lan, "link", "set", "lo", "up")
        _ip("-n", self.lan, "link", "add", "br0", "type", "bridge", "mcast_snooping", "0")
        _ip("-n", self.lan, "link", "set", "br0", "up")
        for i, h in enumerate(self.hosts):
            ns = self.ns[h]
            _ip("netns", "add", ns)
            _ip("-n", ns, "link", "set", "lo", "up")
            _ip("link", "add", "eth0", "netns", ns, "type", "veth", "peer", "name", f"port{i}", "netns", self.lan)
            _ip("-n", ns, "addr", "add", f"{self.addr(h)}/24", "dev", "eth0")
            _ip("-n", ns, "link", "set", "eth0", "up")
            _ip("-n", ns, "route", "add", "239.255.0.0/16", "dev", "eth0")
            _ip("-n", self.lan, "link", "set", f"port{i}", "master", "br0")
            _ip("-n", self.lan, "link", "set", f"port{i}", "up")
        if self.solo:
            _ip("netns", "add", self.ns["solo"])
            _ip("-n", self.ns["solo"], "link", "set", "lo", "up", "multicast", "on")
            _ip("-n", self.ns["solo"], "route", "add", "239.255.0.0/16", "dev", "lo")
        return self

    def routes(self, host: str) -> list[str]:
        return _ip("-n", self.ns[host], "route", "show", "table", "all").stdout.splitlines()

    def link(self, host: str, up: bool):
        """The host's cable at the switch: its bridge port down or up."""
        _ip("-n", self.lan, "link", "set", f"port{self.hosts.index(host)}", "up" if up else "down")

    def argv(self, host: str, argv: list[str]) -> list[str]:
        return ["ip", "netns", "exec", self.ns[host], *argv]

    def down(self):
        for ns in [*self.ns.values(), self.lan]:
            _ip("netns", "del", ns, check=False)
