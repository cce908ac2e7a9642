"""Starting pelletdemd for the Python tests: on a free loopback port, with the port read from
its `listening on HOST:PORT` line."""
import re
import subprocess


def start_daemon(pelletdemd, store, extra=(), stderr=subprocess.DEVNULL):
    """Returns (process, "127.0.0.1:PORT"); raises RuntimeError if it does not start."""
    p = subprocess.Popen([pelletdemd, "--listen", "127.0.0.1:0", "--store", store, *extra],
                         stdout=subprocess.PIPE, stderr=stderr, text=True)
    line = p.stdout.readline()
    m = re.match(r"listening on (127\.0\.0\.1:\d+)", line)
    if not m:
        p.kill()
        raise RuntimeError("pelletdemd did not start: %r" % line)
    return p, m.group(1)
