"""Read-only output folders (issue 16, item 8, non-video): a one-line message naming the
folder, exit 2, nothing written.

The tests run as root in CI, where permission bits stop nothing; the folder is made
*immutable* instead (``chattr +i``: not even root can create a file in it; the test is
skipped where ``chattr`` is unavailable or unsupported by the file system).
"""

from __future__ import annotations

import shutil
import subprocess

import pytest


@pytest.fixture
def ro_dir(tmp_path):
    d = tmp_path / "ro"
    d.mkdir()
    if shutil.which("chattr") is None:
        pytest.skip("chattr is absent")
    r = subprocess.run(["chattr", "+i", str(d)], capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip(f"chattr +i unsupported here: {r.stderr.strip()}")
    try:
        (d / "probe").touch()
    except OSError:
        pass
    else:  # pragma: no cover - the folder is still writable: the test would say nothing
        subprocess.run(["chattr", "-i", str(d)], check=True)
        pytest.skip("an immutable folder is writable here")
    yield d
    subprocess.run(["chattr", "-i", str(d)], check=True)


@pytest.mark.parametrize(
    "args, target",
    [
        (["simulate", "--u0", "0.3", "--n-runs", "20", "--out", "{ro}/a.h5"], "{ro}"),
        (
            ["simulate", "--u0", "0.3", "--n-runs", "20", "--no-checkpoint", "--out", "{ro}/a.h5"],
            "{ro}",
        ),
        (["spike-scan", "--u0", "0.3", "--out", "{ro}/s.h5"], "{ro}"),
        (["synth", "logs", "--kind", "rigid", "--out", "{ro}"], "{ro}"),
        (["synth", "logs", "--kind", "rigid", "--out", "{ro}/logs"], "{ro}/logs"),
        (["bench", "--quick", "--only", "throughput", "--out", "{ro}"], "{ro}"),
        (["bench", "--quick", "--only", "throughput", "--out", "{ro}/b"], "{ro}/b"),
    ],
    ids=[
        "simulate",
        "simulate-no-checkpoint",
        "spike-scan",
        "synth-logs",
        "synth-logs-subfolder",
        "bench",
        "bench-subfolder",
    ],
)
def test_read_only_output_folder_is_one_line_exit_2(invoke_cli, ro_dir, args, target):
    code, out, err = invoke_cli(*[a.format(ro=ro_dir) for a in args])
    assert code == 2, err
    assert "internal error" not in err
    lines = [ln for ln in err.splitlines() if ln.startswith("valvectl: error")]
    assert (
        len(lines) == 1
        and f"cannot write in the folder {target.format(ro=ro_dir)}" in lines[0]
        and "--out" in lines[0]
    )
    assert list(ro_dir.iterdir()) == []
