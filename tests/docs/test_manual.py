#!/usr/bin/env python3
"""The manual (docs/manual.md) names every scenario field of the proto and every command and
option of the CLI and of pelletdemd, as their --help lists them: a field or option added
without its documentation fails here.
  test_manual.py MANUAL SCENARIO_PROTO PELLETDEM PELLETDEMD
"""
import re
import subprocess
import sys


def camel(snake):
    parts = snake.split("_")
    return parts[0] + "".join(p.title() for p in parts[1:])


def options(help_text):
    """--long options and subcommands of a CLI11 help text."""
    opts = set(re.findall(r"^\s+(?:-\w,)?(--[a-z][a-z0-9-]*)", help_text, re.M))
    subs = set()
    if "Subcommands:" in help_text:
        for line in help_text.split("Subcommands:", 1)[1].splitlines():
            m = re.match(r"^  ([a-z][a-z-]*)\s", line)
            if m:
                subs.add(m.group(1))
    return opts - {"--help"}, subs


def main():
    manual_path, proto_path, cli, daemon = sys.argv[1:5]
    manual = open(manual_path).read()
    missing = []
    for line in open(proto_path):
        m = re.match(r"\s*(?:optional\s+|repeated\s+)?[A-Za-z0-9_.]+\s+([a-z0-9_]+)\s*=\s*\d+\s*;", line)
        if m and "`%s`" % camel(m.group(1)) not in manual and "`%s`" % m.group(1) not in manual:
            missing.append("scenario field %s (`%s`)" % (m.group(1), camel(m.group(1))))

    def walk(path):
        text = subprocess.run([cli] + path + ["--help"], capture_output=True, text=True).stdout
        opts, subs = options(text)
        for o in sorted(opts):
            if o not in manual:
                missing.append("option %s of pelletdem %s" % (o, " ".join(path)))
        for s in sorted(subs):
            if not re.search(r"`%s[ `]" % re.escape(" ".join(path + [s])), manual):
                missing.append("command pelletdem %s" % " ".join(path + [s]))
            walk(path + [s])

    walk([])
    dtext = subprocess.run([daemon, "--help"], capture_output=True, text=True).stdout
    for o in sorted(options(dtext)[0]):
        if o not in manual:
            missing.append("pelletdemd option %s" % o)
    for m in missing:
        print("not in the manual: " + m)
    print("[manual] %d missing" % len(missing))
    return 1 if missing else 0


if __name__ == "__main__":
    sys.exit(main())
