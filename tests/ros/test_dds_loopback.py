"""DDS stays on 127.0.0.1 (rope_sim.adapters.ros_env and the packaged Fast DDS profile).

The end-to-end tests start the real ``sim`` process and list its sockets from the kernel's
tables (``/proc/<pid>/fd`` and ``/proc/<pid>/net/udp``, the same data as ``ss -uanp``), after a
plain rclpy client (no rope_sim settings: ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` or nothing,
as a user's ``ros2 param`` shell has) reached the ``/world`` parameter services, so discovery and
the data paths are all open by then. Every socket the sim reads is on 127.0.0.1. The two that are
not (rmw_fastrtps' own UDPv4 transport under the LOCALHOST range: one on the wildcard address, one on the
machine's external address) are shown to be send sockets nothing is taken from: no thread of
the process waits on them (``/proc/<pid>/task/*/syscall``), and datagrams sent over loopback to
the wildcard one stay in its kernel queue while those sent to a DDS receive socket are taken.
A control run with ``ROPE_SIM_DDS=network`` shows that both checks see sockets beyond the
loopback interface being read when they are.
"""
from __future__ import annotations

import ipaddress
import json
import os
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import psutil
import pytest

import proc_sockets
import ros_probe
from rope_sim.adapters import ros_env
from rope_sim.adapters.ros_env import PROFILE_PATH, configure_dds

LOOPBACK_IP = "127.0.0.1"

# A client as a user's shell runs it: plain rclpy, none of rope_sim's DDS settings.
PLAIN_CLIENT = r'''
import json, sys, time
import rclpy
from rcl_interfaces.srv import GetParameters, ListParameters

rclpy.init()
node = rclpy.create_node("plain_param_client")

def call(srv, name, req):
    cli = node.create_client(srv, name)
    if not cli.wait_for_service(timeout_sec=float(sys.argv[1])):
        print(json.dumps({"error": f"{name} not available"})); sys.exit(1)
    fut = cli.call_async(req)
    rclpy.spin_until_future_complete(node, fut, timeout_sec=10.0)
    if fut.result() is None:  # say what the client saw, to tell a lost answer from a crowded domain
        print(json.dumps({"error": f"no answer from {name}", "nodes": node.get_node_names_and_namespaces(),
                          "clock_publishers": node.count_publishers("/clock")}))
        sys.exit(1)
    return fut.result()
names = call(ListParameters, "/world/list_parameters", ListParameters.Request()).result.names
got = call(GetParameters, "/world/get_parameters", GetParameters.Request(names=["physics.rate"]))
print(json.dumps({"names": sorted(names), "physics.rate": got.values[0].integer_value}))
node.destroy_node(); rclpy.shutdown()
'''


def _unspecified(ip: str) -> bool:
    """Whether ``ip`` is the wildcard address a socket binds to listen on every interface."""
    return ipaddress.ip_address(ip).is_unspecified


def plain_env(domain: int, discovery_range: str | None = "LOCALHOST") -> dict:
    """A user's shell: no rope_sim settings, the given range (None: unset, ROS's default)."""
    env = {k: v for k, v in os.environ.items()
           if k not in ros_env.PROFILE_VARS and k not in (ros_env.MODE_VAR, ros_env.RANGE_VAR)}
    env["ROS_DOMAIN_ID"] = str(domain)
    if discovery_range is not None:
        env[ros_env.RANGE_VAR] = discovery_range
    return env


def sockets(pid: int) -> list[tuple[str, str, int]]:
    """(type, local address, port) of every IPv4/IPv6 socket of process ``pid``."""
    out = []
    for c in psutil.Process(pid).net_connections(kind="inet"):
        kind = "udp" if c.type == 2 else "tcp"  # SOCK_DGRAM = 2
        out.append((kind, c.laddr.ip, c.laddr.port))
    return sorted(out)


def _until(cond, timeout: float = ros_probe.WAIT) -> bool:
    end = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > end:
            return False
        time.sleep(0.02)
    return True


def check_nothing_foreign_is_read(pid: int) -> dict:
    """Assert that process ``pid`` reads only sockets on 127.0.0.1, and that datagrams arriving at
    any of its sockets on a wildcard address are never taken. Only loopback traffic is sent.
    Returns what was found, for the test's output."""
    socks = proc_sockets.udp_sockets(pid)
    assert socks, f"process {pid} has no UDP sockets: the listing is broken"
    assert not any(kind == "tcp" for kind, _, _ in sockets(pid)), sockets(pid)
    foreign = [s for s in socks if not s.loopback]
    read, threads = proc_sockets.read_fds(pid)
    receivers = [s for s in socks if s.fd in read]
    assert receivers, ("no thread waits on any socket: the thread listing is broken", socks, threads)
    assert all(s.loopback for s in receivers), (receivers, threads)
    wildcard = [s for s in foreign if _unspecified(s.ip)]
    if wildcard:
        # The clock is a socket the process does read: once the datagrams sent to it at the same
        # time are taken, the process had its chance to take the others too.
        control = receivers[0]
        for s in wildcard:
            proc_sockets.send_to(s.port, 5)
        proc_sockets.send_to(control.port, 5)
        assert _until(lambda: proc_sockets.queued_bytes(pid, control.inode) == 0), \
            ("the process never took datagrams from its DDS receive socket", control)
        proc_sockets.send_to(control.port, 5)  # and once more, after the first batch was taken
        assert _until(lambda: proc_sockets.queued_bytes(pid, control.inode) == 0)
        for s in wildcard:
            assert proc_sockets.queued_bytes(pid, s.inode) > 0, (s, "took what arrived")
    read_again, threads = proc_sockets.read_fds(pid)
    assert not {s.fd for s in foreign} & read_again, (foreign, threads)
    return {"sockets": socks, "read": sorted(read | read_again), "foreign": foreign}


def run_sim_and_list(tmp_path: Path, domain: int, mode: str, extra_env: dict | None = None,
                     client_range: str | None = "LOCALHOST", check=None):
    """Start sim in ``mode``, reach it with the plain client; return its sockets, the client's
    answer, the files the sim has mapped and what ``check(pid)`` returned while it ran."""
    env = ros_probe.sim_env(domain)
    env["ROPE_SIM_DDS"] = mode
    env.update(extra_env or {})
    if mode == "network":
        for var in ros_env.PROFILE_VARS:
            env.pop(var, None)
    log = tmp_path / f"sim_{mode}.log"
    with open(log, "wb") as out:
        proc = subprocess.Popen([sys.executable, "-m", "rope_sim.sim"], env=env, stdout=out,
                                stderr=subprocess.STDOUT, cwd=str(ros_probe.REPO))
    try:
        client = subprocess.run([sys.executable, "-c", PLAIN_CLIENT, str(ros_probe.WAIT)],
                                env=plain_env(domain, client_range), capture_output=True, text=True,
                                timeout=ros_probe.WAIT + 20)
        assert client.returncode == 0, (client.stdout, client.stderr, log.read_text())
        answer = json.loads(client.stdout.strip().splitlines()[-1])
        assert proc.poll() is None, log.read_text()
        maps = [m.path for m in psutil.Process(proc.pid).memory_maps()]
        checked = check(proc.pid) if check else None
        return sockets(proc.pid), answer, maps, checked
    finally:
        assert ros_probe.stop(proc) == 0, log.read_text()


# --- the environment -----------------------------------------------------------------------

def test_loopback_is_the_default_with_localhost_and_the_profile():
    for start in ({}, {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"},
                  {"ROS_AUTOMATIC_DISCOVERY_RANGE": ""}, {"ROPE_SIM_DDS": "loopback"}):
        env = dict(start)
        setup = configure_dds(env)
        assert setup.mode == "loopback" and setup.notes == []
        assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"  # the project's rule
        for var in ros_env.PROFILE_VARS:
            assert env[var] == str(PROFILE_PATH)
        again = dict(env)
        assert configure_dds(again).notes == [] and again == env  # idempotent (child processes)


def test_loopback_drops_settings_that_widen_dds_with_a_note_each():
    env = {"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET", "FASTDDS_BUILTIN_TRANSPORTS": "UDPv4",
           "ROS_STATIC_PEERS": "192.0.2.7", "ROS_LOCALHOST_ONLY": "1",
           "FASTRTPS_DEFAULT_PROFILES_FILE": "/etc/my_profile.xml"}
    notes = configure_dds(env).notes
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert env["FASTRTPS_DEFAULT_PROFILES_FILE"] == str(PROFILE_PATH)
    for var in ("FASTDDS_BUILTIN_TRANSPORTS", "ROS_STATIC_PEERS", "ROS_LOCALHOST_ONLY"):
        assert var not in env
    text = "\n".join(notes)
    for var in ("SUBNET", "FASTDDS_BUILTIN_TRANSPORTS", "ROS_STATIC_PEERS", "/etc/my_profile.xml"):
        assert var in text
    assert all("ROPE_SIM_DDS=network" in n for n in notes)
    # Every process that calls rclpy.init runs with LOCALHOST, whatever range the shell has.
    for other in ("OFF", "SYSTEM_DEFAULT", "subnet"):
        env = {"ROS_AUTOMATIC_DISCOVERY_RANGE": other}
        notes = configure_dds(env).notes
        assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
        assert len(notes) == 1 and other in notes[0] and "ROPE_SIM_DDS=network" in notes[0]


def test_network_mode_leaves_the_ros_environment_alone():
    env = {"ROPE_SIM_DDS": "network", "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET",
           "ROS_STATIC_PEERS": "192.0.2.7", "FASTDDS_DEFAULT_PROFILES_FILE": "/etc/mine.xml",
           "FASTRTPS_DEFAULT_PROFILES_FILE": str(PROFILE_PATH)}  # inherited from a loopback parent
    before = dict(env)
    assert configure_dds(env).mode == "network"
    del before["FASTRTPS_DEFAULT_PROFILES_FILE"]
    assert env == before


def test_unknown_mode_is_refused_by_name_and_changes_nothing(capsys, monkeypatch):
    env = {"ROPE_SIM_DDS": "lan", "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    with pytest.raises(ValueError, match="ROPE_SIM_DDS='lan'"):
        configure_dds(env)
    assert env == {"ROPE_SIM_DDS": "lan", "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    monkeypatch.setenv("ROPE_SIM_DDS", "lan")
    with pytest.raises(SystemExit) as stop:
        ros_env.ensure_loopback_env("sim")
    assert stop.value.code == 2
    assert "[sim] error: ROPE_SIM_DDS='lan'" in capsys.readouterr().err


def test_profile_whitelists_loopback_keeps_shared_memory_and_has_no_multicast():
    ns = {"d": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}
    root = ET.parse(PROFILE_PATH).getroot()
    kinds = {t.findtext("d:transport_id", namespaces=ns): t for t in
             root.iterfind(".//d:transport_descriptor", ns)}
    assert {t.findtext("d:type", namespaces=ns) for t in kinds.values()} == {"SHM", "UDPv4"}
    udp = next(t for t in kinds.values() if t.findtext("d:type", namespaces=ns) == "UDPv4")
    assert [a.text for a in udp.iterfind("d:interfaceWhiteList/d:address", ns)] == [LOOPBACK_IP]
    participant = root.find(".//d:participant", ns)
    assert participant.get("is_default_profile") == "true"
    rtps = participant.find("d:rtps", ns)
    assert rtps.findtext("d:useBuiltinTransports", namespaces=ns) == "false"
    assert sorted(t.text for t in rtps.iterfind("d:userTransports/d:transport_id", ns)) == sorted(kinds)
    assert rtps.find(".//d:metatrafficMulticastLocatorList", ns) is None
    peers = [a.text for a in rtps.iterfind(".//d:initialPeersList//d:address", ns)]
    assert peers == [LOOPBACK_IP]


# --- the real process ----------------------------------------------------------------------

@pytest.mark.ros
@pytest.mark.slow
@pytest.mark.parametrize("client_range", ["LOCALHOST", None], ids=["client_localhost", "client_default"])
def test_sim_reads_only_loopback_and_a_plain_client_reaches_it(tmp_path, ros_domain_id, client_range):
    # The sim's shell says LOCALHOST, as the Makefile and the docs' commands do; the client's
    # shell has LOCALHOST or nothing at all (ROS's default range).
    found, answer, maps, checked = run_sim_and_list(
        tmp_path, ros_domain_id, "loopback", {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"},
        client_range, check=check_nothing_foreign_is_read)
    print("sim sockets, ROPE_SIM_DDS=loopback:", checked)
    assert "physics.rate" in answer["names"] and answer["physics.rate"] > 0
    assert all(kind == "udp" for kind, _, _ in found), found
    # What stays off 127.0.0.1 is rmw_fastrtps' LOCALHOST transport's send sockets: at most one on
    # the wildcard address and one per address of this machine, none of them read (checked above).
    foreign = checked["foreign"]
    assert sum(_unspecified(s.ip) for s in foreign) <= 1, foreign
    assert all(s.ip in _host_addresses() or _unspecified(s.ip) for s in foreign), foreign
    # Shared memory stays the transport between processes of this machine.
    assert any(m.startswith("/dev/shm/fastrtps_") for m in maps), maps


def _host_addresses() -> set[str]:
    return {a.address for addrs in psutil.net_if_addrs().values() for a in addrs
            if a.family == 2}  # AF_INET


@pytest.mark.ros
@pytest.mark.slow
def test_network_mode_is_the_opt_out_and_the_checks_see_it(tmp_path, ros_domain_id):
    def wildcard_read(pid):
        socks = proc_sockets.udp_sockets(pid)
        read, threads = proc_sockets.read_fds(pid)
        with pytest.raises(AssertionError):  # the loopback mode's check fails here, as it must
            check_nothing_foreign_is_read(pid)
        return [s for s in socks if s.fd in read and not s.loopback], threads

    found, answer, _, (read_foreign, threads) = run_sim_and_list(
        tmp_path, ros_domain_id, "network", {"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"},
        check=wildcard_read)
    print("sim sockets, ROPE_SIM_DDS=network:", found)
    assert "physics.rate" in answer["names"]
    assert {ip for _, ip, _ in found} - {LOOPBACK_IP}, found  # the wildcard and the host's addresses
    # The thread listing that finds nothing foreign read in loopback mode finds it here.
    assert read_foreign, threads


def test_sim_refuses_an_unknown_mode_before_starting_ros(tmp_path):
    env = dict(ros_probe.sim_env(1), ROPE_SIM_DDS="lan")
    res = subprocess.run([sys.executable, "-m", "rope_sim.sim"], env=env, capture_output=True, text=True,
                         timeout=60, cwd=str(tmp_path))
    assert res.returncode == 2, res.stderr
    assert "[sim] error: ROPE_SIM_DDS='lan'" in res.stderr and "Traceback" not in res.stderr
