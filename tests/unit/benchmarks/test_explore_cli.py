"""``cogmap bench explore`` refuses bad arguments with one line, before running anything."""

from __future__ import annotations

import pytest

from benchmarks.explore import main


@pytest.mark.parametrize(("argv", "says"), [
    (["--suite", "dev", "--worlds", "depot"], "either --suite or --worlds"),
    (["--suite", "dev", "--starts", "0"], "--starts must be 1 to 5"),
    (["--suite", "dev", "--starts", "6"], "--starts must be 1 to 5"),
    (["--suite", "dev", "--jobs", "0"], "--jobs must be at least 1"),
    (["--suite", "dev", "--planners", "aif,astar"], "--planners: astar: choose from aif, frontier, oracle"),
    (["--suite", "dev", "--planners", ","], "--planners: empty"),
    (["--worlds", "warehouse_mini,atlantis"], "--worlds: atlantis"),
    (["--suite", "nowhere"], "no suite 'nowhere'"),
    (["--suite", "dev", "--starts", "two"], "invalid int value"),
])
def test_bad_arguments_are_one_line(argv: list[str], says: str, capsys: pytest.CaptureFixture[str], tmp_path) -> None:
    with pytest.raises(SystemExit) as info:
        main([*argv, "--out", str(tmp_path / "out"), "--cache", str(tmp_path / "cache")])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert says in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "out").exists()


def test_a_bad_suite_file_is_one_line(tmp_path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text('[[worlds]]\nname = "depot"\nstarts = 0\n')
    with pytest.raises(SystemExit):
        main(["--suite", str(bad), "--out", str(tmp_path / "out"), "--cache", str(tmp_path / "cache")])
    err = capsys.readouterr().err
    assert "worlds.0.starts" in err and len(err.strip().splitlines()) == 1
