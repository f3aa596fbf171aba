"""franky-sim (a simulator speaking libfranka's network protocol) on a loopback address."""

from __future__ import annotations

import contextlib
import os
import socket
import subprocess
import sys
import time

import pytest

FRANKA_PORTS = (1337, 1338)  # robot and gripper command ports (fixed by libfranka)


def _free_loopback_host() -> str:
    """127.0.0.1 if libfranka's ports are free there, else the next free 127.0.0.x."""
    for last in range(1, 64):
        host = f"127.0.0.{last}"
        try:
            for port in FRANKA_PORTS:
                with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
                    s.bind((host, port))
            return host
        except OSError:
            continue
    raise RuntimeError("no loopback address with ports 1337/1338 free")


def _die_with_parent() -> None:
    """Linux: the server gets SIGTERM if pytest dies before its teardown (a crash)."""
    try:
        import ctypes
        import signal

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except OSError:
        pass


@contextlib.contextmanager
def running_franky_sim(log_dir):
    """``franky-sim --simulator mujoco`` (headless, loopback only) on a free address, yielded as
    ``(host, process)``; stopped afterwards (a test may kill it earlier)."""
    pytest.importorskip("franky", reason="the franka extra is not installed (pip install 'afford[franka]')")
    pytest.importorskip("franky_sim", reason="franky-sim is not installed (pip install 'afford[franka-sim]')")
    host = _free_loopback_host()
    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}  # headless: it never renders
    log = log_dir / "server.log"
    with open(log, "w") as out:  # a file, not a pipe: a full pipe would stall the simulator
        proc = subprocess.Popen(
            [sys.executable, "-m", "franky_sim.run_server", "--simulator", "mujoco", "--hostname", host],
            stdout=out, stderr=subprocess.STDOUT, env=env, preexec_fn=_die_with_parent,
        )
    deadline = time.monotonic() + 60.0
    try:
        while "Connect to the server" not in log.read_text():
            if proc.poll() is not None:
                raise RuntimeError(f"franky-sim exited with {proc.returncode}: {log.read_text()}")
            if time.monotonic() > deadline:
                raise RuntimeError(f"franky-sim did not come up within 60 s: {log.read_text()}")
            time.sleep(0.2)
        yield host, proc
    finally:
        if proc.poll() is None:
            proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=10)


@pytest.fixture(scope="session")
def franka_sim_host(tmp_path_factory):
    """A franky-sim for the whole session (its address)."""
    with running_franky_sim(tmp_path_factory.mktemp("franky-sim")) as (host, _proc):
        yield host
