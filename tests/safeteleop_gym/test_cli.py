"""The safeteleop command wires every subcommand and shows each one's own options."""

import pytest

from safeteleop_gym import cli


def test_top_level_help_lists_every_subcommand(capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(["--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    for name in [*cli.SUBCOMMANDS, "perf"]:
        assert name in out


@pytest.mark.parametrize("argv", [["sitl", "--help"], ["perf", "env", "--help"], ["bench", "--help"]])
def test_subcommand_help_shows_its_own_options(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(argv)
    assert exc.value.code == 0
    assert "--" in capsys.readouterr().out.split("options:")[-1].replace("--help", "")


def test_unknown_subcommand_is_a_usage_error(capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(["fly-to-the-moon"])
    assert exc.value.code == 2
    assert "invalid choice" in capsys.readouterr().err
