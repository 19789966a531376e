"""Every Python example of docs/extending.md runs as written: each code block, extracted,
runs in a fresh interpreter (they register parts, some under the same names), with exit
status 0; and ``carrynet check-part`` passes on the examples' parts."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "extending.md"


def python_blocks() -> list[str]:
    """The ```python blocks of docs/extending.md, in order; a block the text says is
    "Appended to the block above" is joined to it."""
    text = DOC.read_text()
    out: list[str] = []
    for m in re.finditer(r"^```python\n(.*?)^```", text, flags=re.S | re.M):
        before = text[: m.start()].rsplit("```", 1)[-1]
        if "Appended to the block above" in before and out:
            out[-1] += m.group(1)
        else:
            out.append(m.group(1))
    return out


def test_the_doc_has_its_examples():
    assert len(python_blocks()) >= 6  # params, MAC, AIMD, leadership, dynamic, profile


#: Runs each block in a namespace of its own, in one fresh interpreter (one import of
#: carrynet for all); prints the index of each block that ran.
RUNNER = """
import sys, traceback
blocks = eval(sys.stdin.read())
for i, code in enumerate(blocks):
    try:
        exec(compile(code, f"<docs/extending.md block {i}>", "exec"), {"__name__": f"block{i}"})
    except BaseException:
        traceback.print_exc()
        sys.exit(f"block {i} failed")
    print("ran", i, flush=True)
# and every part the blocks registered keeps the rules of carrynet check-part
from carrynet.net.checkpart import check_part, parts_of
for part in parts_of("module block"):
    check_part(part)
    print("checked", part.name, flush=True)
"""


def test_each_python_block_runs_as_written(tmp_path):
    blocks = python_blocks()
    env = dict(os.environ, PYTHONPATH=str(ROOT / "src"), CARRYNET_LOG_DIR=str(tmp_path))
    proc = subprocess.run(
        [sys.executable, "-c", RUNNER], input=repr(blocks), cwd=tmp_path, env=env,
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    lines = proc.stdout.split("\n")
    assert lines[: len(blocks)] == [f"ran {i}" for i in range(len(blocks))]
    checked = sorted(line.split()[1] for line in lines[len(blocks) :] if line)
    assert checked == ["aimd", "aimd_compiled", "shuffled_cycles", "slotted_aloha", "to_one"]
