"""config/fastdds_localhost.xml keeps DDS on loopback: nodes started with it communicate, and
none of the node's UDP sockets is bound to 0.0.0.0 or to another interface's address.

Jazzy's Fast DDS (2.x) reads the profile from ``FASTRTPS_DEFAULT_PROFILES_FILE``, Fast DDS 3.x
from ``FASTDDS_DEFAULT_PROFILES_FILE``; both are set, as the README says.  The discovery range
is left at ROS's default (SUBNET): the profile itself confines the traffic to 127.0.0.1, while
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` makes rmw_fastrtps open extra send sockets on
0.0.0.0 and on every interface (checked below).  Before anything runs with the SUBNET range,
a participant with the profile and discovery OFF proves that the profile loads and binds
only loopback, so a broken profile never sends discovery traffic to the LAN.
"""

from __future__ import annotations

import ipaddress
import json
import subprocess
import time

import pytest
from rosutil import PYTHON, REPO, domain_id, have_rclpy, ros_args, ros_env

pytestmark = [
    pytest.mark.ros,
    pytest.mark.slow,
    pytest.mark.skipif(not have_rclpy(), reason="rclpy (ROS 2 Jazzy wheels) not installed"),
]

PROFILE = REPO / "config" / "fastdds_localhost.xml"

# a participant (one publisher) that prints its own inet sockets as JSON, then exits
_PROBE = r"""
import json, time, psutil, rclpy
from std_msgs.msg import Float64
rclpy.init()
node = rclpy.create_node("flexride_socket_probe")
node.create_publisher(Float64, "probe", 10)
time.sleep(1.0)
print(json.dumps(sorted({(c.laddr.ip, c.laddr.port)
                         for c in psutil.Process().net_connections(kind="udp")})))
node.destroy_node()
rclpy.shutdown()
"""

# a subscriber to the sim node's bounce topic; prints how many messages it got
_SUBSCRIBER = r"""
import sys, time, rclpy
from std_msgs.msg import Float64
rclpy.init()
node = rclpy.create_node("flexride_loopback_listener")
got = []
node.create_subscription(Float64, "bounce", lambda m: got.append(m.data), 100)
end = time.monotonic() + float(sys.argv[1])
while time.monotonic() < end and len(got) < int(sys.argv[2]):
    rclpy.spin_once(node, timeout_sec=0.1)
print(len(got), flush=True)
node.destroy_node()
rclpy.shutdown()
"""


def _profile_env(domain: int, discovery: str, **extra: str) -> dict[str, str]:
    env = ros_env(
        domain,
        {
            "ROS_AUTOMATIC_DISCOVERY_RANGE": discovery,
            "FASTRTPS_DEFAULT_PROFILES_FILE": str(PROFILE),
            "FASTDDS_DEFAULT_PROFILES_FILE": str(PROFILE),
            **extra,
        },
    )
    env.pop("RMW_IMPLEMENTATION", None)  # the default, rmw_fastrtps_cpp
    return env


def _probe_start(env: dict[str, str]) -> subprocess.Popen:
    return subprocess.Popen(
        [PYTHON, "-c", _PROBE], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )


def _probe_result(p: subprocess.Popen) -> list[tuple[str, int]]:
    out, err = p.communicate(timeout=60)
    assert p.returncode == 0, out + err
    return [tuple(s) for s in json.loads(out.strip().splitlines()[-1])]


def _off_loopback(socks) -> list[tuple[str, int]]:
    """Sockets bound to an address that is neither loopback nor the multicast group."""
    return [
        (ip, port)
        for ip, port in socks
        if not (ipaddress.ip_address(ip).is_loopback or ipaddress.ip_address(ip).is_multicast)
    ]


@pytest.fixture(scope="module")
def probes():
    """The sockets of three probe participants, run at the same time (each sleeps 1 s):
    ``profile_off`` (the profile, discovery OFF), ``default_off`` (no profile, discovery OFF:
    nothing is sent) and ``profile_localhost`` (the profile, LOCALHOST range)."""
    assert PROFILE.is_file()
    default_off = ros_env(domain_id(), {"ROS_AUTOMATIC_DISCOVERY_RANGE": "OFF"})
    for var in ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE"):
        default_off.pop(var, None)
    default_off["SKIP_DEFAULT_XML_FILE"] = "1"
    envs = {
        "profile_off": _profile_env(domain_id(), "OFF"),
        "default_off": default_off,
        "profile_localhost": _profile_env(domain_id(), "LOCALHOST"),
    }
    procs = {name: _probe_start(env) for name, env in envs.items()}
    try:
        return {name: _probe_result(p) for name, p in procs.items()}
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.kill()
                p.communicate(timeout=10)


@pytest.fixture(scope="module")
def profile_loads(probes):
    socks = probes["profile_off"]
    assert socks and not _off_loopback(socks), socks
    return socks


def test_without_the_profile_fast_dds_binds_every_interface(probes):
    """The reason for the profile: the default transports bind 0.0.0.0 (discovery OFF, so
    nothing is sent)."""
    assert "0.0.0.0" in {ip for ip, _ in probes["default_off"]}


def test_localhost_discovery_range_adds_sockets_on_all_interfaces(probes, profile_loads):
    """Why the README says to leave the range at its default with the profile."""
    socks = probes["profile_localhost"]
    assert _off_loopback(socks), socks


def test_node_and_subscriber_communicate_on_loopback_only(profile_loads):
    """A 5 s run: its first message reaches the subscriber 1-3 s after the node's start-up
    line (measured with others' suites running, load 7); the subscriber needs 200 (0.2 s)."""
    import psutil

    dom = domain_id()
    env = _profile_env(dom, "SUBNET")
    sub = subprocess.Popen(
        [PYTHON, "-c", _SUBSCRIBER, "40", "200"],
        env=env,
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    node = subprocess.Popen(
        [PYTHON, "-m", "flexride_ros.ros.sim_node"]
        + ros_args({"duration": 5.0, "comfort.rate_hz": 0.0}),
        env=env,
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    socks: set[tuple[str, int]] = set()
    try:
        proc = psutil.Process(node.pid)
        end = time.monotonic() + 30.0
        while node.poll() is None and time.monotonic() < end:
            try:
                for p in [proc] + proc.children(recursive=True):
                    socks |= {(c.laddr.ip, c.laddr.port) for c in p.net_connections(kind="udp")}
            except psutil.NoSuchProcess:
                break
            time.sleep(0.25)
        out_sub, _ = sub.communicate(timeout=60)
        out_node, _ = node.communicate(timeout=60)
    finally:
        for p in (sub, node):
            if p.poll() is None:
                p.kill()
                p.wait(timeout=10)
    assert node.returncode == 0, out_node
    assert sub.returncode == 0, out_sub
    assert int(out_sub.strip().splitlines()[-1]) >= 200, (out_sub, out_node)  # they communicate
    assert socks, "no UDP socket of the node seen"
    assert not _off_loopback(socks), sorted(socks)
    assert all(ip != "0.0.0.0" for ip, _ in socks)
