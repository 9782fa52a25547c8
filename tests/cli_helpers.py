"""Running the ``sessile`` command line in-process, for the CLI tests."""
from __future__ import annotations

import re

from sessile.cli import main


def run_cli(capsys, *args) -> tuple[int, str, str]:
    """Run the console entry point in-process; returns (exit status, stdout, stderr)."""
    try:
        main([str(a) for a in args])
        code = 0
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    captured = capsys.readouterr()
    return code, captured.out, captured.err


#: The one line a process logs while it compiles a kernel family the first time (any test can
#: be the first user of a family in its pytest-xdist worker); not part of the error.
_COMPILING = re.compile(r"^sessile: WARNING: compiling .+ \(first run only\)\.\.\.$")


def assert_one_line_error(code: int, err: str, *fragments: str) -> None:
    """Exit status 2 and exactly one ``sessile: error: ...`` line holding every fragment
    (besides a first run's "compiling ... (first run only)..." notice)."""
    assert code == 2, err
    lines = [line for line in err.strip().splitlines() if not _COMPILING.match(line)]
    assert len(lines) == 1, err
    assert lines[0].startswith("sessile: error: ") and "Traceback" not in err
    for fragment in fragments:
        assert fragment in lines[0], (fragment, lines[0])


def assert_simulate_refuses(tmp_path, capsys, toml: str, *fragments: str) -> None:
    """``sessile simulate`` of the config text ``toml`` exits 2 with one error line holding
    every fragment, and writes no trajectory."""
    path = tmp_path / "bad.toml"
    path.write_text(toml)
    code, _, err = run_cli(capsys, "simulate", path, "--out", tmp_path / "x.h5", "--steps", "5", "-q")
    assert_one_line_error(code, err, *fragments)
    assert not (tmp_path / "x.h5").exists()
