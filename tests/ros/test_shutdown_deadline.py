"""spin.RosProcess's shutdown deadline: a teardown or an interpreter exit that hangs (rclpy and
Fast DDS can deadlock there) ends the process with status 1 and every thread's stack on stderr,
instead of leaving a process that ignores Ctrl-C. A short deadline is set in the child so that a
test waits one second for it, not ten; the subprocess timeout is only a hang guard."""
from __future__ import annotations

import signal
import subprocess
import sys
import textwrap

import pytest

HANG_GUARD_S = 60.0

PRELUDE = """
    import sys, time
    import rclpy
    from rope_sim.adapters.ros import spin
    spin.SHUTDOWN_DEADLINE_S = 1.0
"""


def run_child(ros_env, body: str) -> subprocess.CompletedProcess:
    code = textwrap.dedent(PRELUDE) + textwrap.dedent(body)
    return subprocess.run([sys.executable, "-c", code], env=ros_env, capture_output=True, text=True,
                          timeout=HANG_GUARD_S, stdin=subprocess.DEVNULL)


@pytest.mark.ros
def test_a_clean_teardown_exits_normally(ros_env):
    out = run_child(ros_env, """
        with spin.RosProcess(["child"]) as ros:
            ros.own(rclpy.create_node("clean"))
        print("left", flush=True)
    """)
    assert out.returncode == 0, out.stderr
    assert "left" in out.stdout and "Timeout" not in out.stderr, out.stderr


@pytest.mark.ros
def test_a_teardown_that_hangs_ends_the_process_with_its_stack(ros_env):
    out = run_child(ros_env, """
        def stuck():
            time.sleep(HANG)
        with spin.RosProcess(["child"]) as ros:
            node = ros.own(rclpy.create_node("stuck"))
            node.destroy_node = stuck  # (the teardown calls it)
        print("left", flush=True)
    """.replace("HANG", repr(HANG_GUARD_S * 2)))
    assert out.returncode == 1, (out.returncode, out.stderr)
    assert "left" not in out.stdout
    assert "Timeout" in out.stderr and "in stuck" in out.stderr and "in __exit__" in out.stderr, out.stderr


@pytest.mark.ros
def test_an_interpreter_exit_that_hangs_after_a_ros_process_ends_it(ros_env):
    out = run_child(ros_env, """
        class Finalizer:  # a native handle whose destructor deadlocks at exit, as DDS's may
            def __del__(self):
                time.sleep(HANG)
        keep = Finalizer()
        with spin.RosProcess(["child"]) as ros:
            ros.own(rclpy.create_node("exiting"))
        print("left", flush=True)
    """.replace("HANG", repr(HANG_GUARD_S * 2)))
    assert out.returncode == 1, (out.returncode, out.stderr)
    assert "left" in out.stdout  # the teardown itself finished
    assert "Timeout" in out.stderr and "in __del__" in out.stderr, out.stderr


@pytest.mark.ros
def test_a_deadline_left_behind_does_not_outlive_the_teardown(ros_env):
    # In a process that goes on after the RosProcess (a test, a tool), the teardown's deadline is
    # cancelled: work after it longer than the deadline is not cut short.
    out = run_child(ros_env, """
        with spin.RosProcess(["child"]) as ros:
            ros.own(rclpy.create_node("goes_on"))
        time.sleep(3 * spin.SHUTDOWN_DEADLINE_S)
        print("still here", flush=True)
    """)
    assert out.returncode == 0, out.stderr
    assert "still here" in out.stdout and "Timeout" not in out.stderr, out.stderr


@pytest.mark.ros
def test_a_ros_process_prints_every_threads_stack_on_a_fatal_signal(ros_env):
    # What a hung process shows when it is aborted (the teleop tests abort one that does not exit).
    code = textwrap.dedent(PRELUDE) + textwrap.dedent("""
        def waiting_forever():
            print("waiting", flush=True)
            time.sleep(HANG)
        with spin.RosProcess(["child"]) as ros:
            ros.own(rclpy.create_node("aborted"))
            waiting_forever()
    """.replace("HANG", repr(HANG_GUARD_S * 2)))
    proc = subprocess.Popen([sys.executable, "-c", code], env=ros_env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, stdin=subprocess.DEVNULL)
    try:
        assert proc.stdout.readline().strip() == "waiting"
        proc.send_signal(signal.SIGABRT)
        _, err = proc.communicate(timeout=HANG_GUARD_S)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == -signal.SIGABRT, (proc.returncode, err)
    assert "Fatal Python error: Aborted" in err and "in waiting_forever" in err, err
