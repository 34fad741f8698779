"""The command line explains itself (issue 14, point 12): --version, help for every
option, an example per command, help when called without a command."""
from __future__ import annotations

import argparse
import subprocess
import sys

from harness import __main__ as cli
from harness import paths


def _parsers():
    """The top parser and each subcommand's, as main() builds them."""
    seen = {}
    orig = argparse.ArgumentParser.parse_args

    def grab(self, argv=None, namespace=None):
        seen["top"] = self
        raise SystemExit(0)
    argparse.ArgumentParser.parse_args = grab
    try:
        try:
            cli.main([])
        except SystemExit:
            pass
    finally:
        argparse.ArgumentParser.parse_args = orig
    top = seen["top"]
    sub = next(a for a in top._actions if isinstance(a, argparse._SubParsersAction))
    return top, sub.choices


def test_every_option_has_help_and_every_command_an_example():
    top, subs = _parsers()
    assert {"sim", "live", "trace", "inspect", "run", "benchmark", "tester"} <= set(subs)
    for name, p in {"": top, **subs}.items():
        assert p.epilog and "python -m harness" in p.epilog and "example" in p.epilog, name
        for a in p._actions:
            if isinstance(a, argparse._SubParsersAction):
                continue
            assert a.help and a.help != argparse.SUPPRESS, (name, a.option_strings or a.dest)


def run(*args):
    return subprocess.run([sys.executable, "-m", "harness", *args], cwd=paths.ROOT, capture_output=True,
                          text=True)


def test_version_names_the_package_and_the_firmware_build():
    r = run("--version")
    assert r.returncode == 0
    import tomllib
    version = tomllib.loads((paths.ROOT / "pyproject.toml").read_text())["project"]["version"]
    assert r.stdout.strip() == f"python -m harness {version}, firmware build {paths.build_id()}"


def test_no_command_prints_the_help():
    r = run()
    assert r.returncode == 2 and r.stdout.startswith("usage: python -m harness") and "examples:" in r.stdout


def test_inspect_seconds_shows_its_default_and_the_until_ctrl_c_mode():
    r = run("inspect", "-h")
    text = " ".join(r.stdout.split())
    assert "default 1.0" in text and "0 = until Ctrl-C" in text
