"""MAVProxy, a ground station we did not write, driven from its own console over pipes
(tests/drivers/test_external_client.py, tests/mission/test_operator_mavproxy.py)."""

from __future__ import annotations

import importlib.util
import os
import queue
import re
import socket
import subprocess
import threading
import time

#: Why the MAVProxy tests skip, or None when MAVProxy is installed.
MISSING = None if importlib.util.find_spec("MAVProxy") is not None and \
    importlib.util.find_spec("serial") is not None else \
    "MAVProxy not installed (pip install pyserial && pip install --no-deps mavproxy)"


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Console:
    """MAVProxy's console over pipes: send commands, wait for output lines."""

    def __init__(self, args: list[str], cwd):
        env = dict(os.environ, HOME=str(cwd))
        env.pop("DISPLAY", None)
        self.proc = subprocess.Popen(args, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     stderr=subprocess.STDOUT, text=True, bufsize=1, cwd=cwd, env=env)
        self.lines: queue.Queue[str] = queue.Queue()
        self.transcript: list[str] = []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            self.lines.put(line.rstrip("\n"))

    def send(self, command: str) -> None:
        self.proc.stdin.write(command + "\n")
        self.proc.stdin.flush()

    def expect(self, pattern: str, timeout: float = 15.0) -> re.Match:
        regex = re.compile(pattern)
        deadline = time.monotonic() + timeout
        while (remaining := deadline - time.monotonic()) > 0:
            try:
                line = self.lines.get(timeout=remaining)
            except queue.Empty:
                break
            self.transcript.append(line)
            if match := regex.search(line):
                return match
        raise AssertionError(f"MAVProxy never printed {pattern!r}; output:\n" + "\n".join(self.transcript[-40:]))

    def close(self) -> None:
        try:
            self.proc.stdin.close()
            self.proc.wait(timeout=10)
        except (subprocess.TimeoutExpired, BrokenPipeError, OSError):
            self.proc.kill()
            self.proc.wait(timeout=5)


def wait_for(condition, timeout: float = 15.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(0.05)
    return condition()
