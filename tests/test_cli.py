"""The `handar` command line: --version, --help on every subcommand, one-line errors."""

from __future__ import annotations

import pytest

from blender_handar import __version__, cli


def test_version(handar):
    r = handar("--version")
    assert r.returncode == 0 and r.stdout.strip() == f"handar {__version__}"


def test_console_script_and_module_agree(root):
    import shutil
    import subprocess

    exe = shutil.which("handar", path=str(root / ".venv" / "bin")) or shutil.which("handar")
    if exe is None:
        pytest.fail("the `handar` console script is not installed (make venv installs it)")
    r = subprocess.run([exe, "--version"], capture_output=True, text=True)
    assert r.returncode == 0 and r.stdout.strip() == f"handar {__version__}"


@pytest.mark.parametrize("command", sorted(cli.COMMANDS))
def test_every_subcommand_has_help(command, capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main([command, "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith(f"usage: handar {command}")


def test_unknown_option_is_one_line_error(handar):
    r = handar("calibrate", "--no-such-option")
    assert r.returncode == 2
    assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_no_command_prints_help(handar):
    r = handar()
    assert r.returncode == 2 and "usage: handar" in r.stdout
