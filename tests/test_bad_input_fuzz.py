"""The fuzz campaign of bad input (``tests/fuzz/fuzz_bad_input.py``) runs, and finds nothing, on a few cases.

The full campaign (a few minutes) is run by hand::

    PYTHONPATH=$PWD .venv/bin/python tests/fuzz/fuzz_bad_input.py
"""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

FUZZ = Path(__file__).resolve().parent / "fuzz" / "fuzz_bad_input.py"


def test_a_short_campaign_finds_no_traceback_hang_or_silent_result(tmp_path, capsys):
    spec = importlib.util.spec_from_file_location("fuzz_bad_input", FUZZ)
    fuzz = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(fuzz)
    out = tmp_path / "fuzz.json"
    argv = ["--classes", "env", "riders", "commands", "--cases", "25", "--memory-gb", "0", "--json", str(out)]
    code = fuzz.main(argv)
    report = json.loads(out.read_text())
    assert code == 0, report["findings"]
    assert all(sum(c.values()) == 25 for c in report["counts"].values())
    assert "all" in capsys.readouterr().out
