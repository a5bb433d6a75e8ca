"""Two runs on one output, and hostile checkpoint chunks (issue 16, items 4, 9, 15).

The race tests use real processes: a ``simulate`` run in a subprocess holds the output
lock while a second run on the same ``--out`` is refused naming it; after a SIGKILL the
lock of the dead run is taken over and the rerun equals a plain run.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from _procs import SIM, VALVECTL, read_t_wait

from valvectl.io.lock import lock_path
from valvectl.scale.checkpoint import checkpoint_dir

SMALL = ["simulate", "--u0", "0.28,0.3", "--n-runs", "400", "--chunk-runs", "100", "--t-max", "40"]


# the first writer: the real CLI in its own process, each chunk slowed to 0.5 s so that
# the second run starts while the first one still holds the output
SLOW = [
    sys.executable,
    "-c",
    """
import time
import valvectl.sim.ensemble as ens
real = ens.run_chunk
def slow(job, chunk):
    time.sleep(0.5)
    return real(job, chunk)
ens.run_chunk = slow
from valvectl.cli.app import main
main()
""",
]


def _start_and_wait_for_a_chunk(out: Path) -> subprocess.Popen:
    part = checkpoint_dir(out)
    proc = subprocess.Popen(
        [*SLOW, "-q", *SIM, "--workers", "1", "--out", str(out)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    t0 = time.monotonic()
    while not (part.is_dir() and any(part.glob("chunk-*.npz"))):
        assert proc.poll() is None, proc.stderr.read().decode()
        assert time.monotonic() - t0 < 90, "no chunk checkpointed within 90 s"
        time.sleep(0.01)
    return proc


def test_second_concurrent_run_is_refused_naming_the_holder_and_stale_lock_taken_over(
    tmp_path, invoke_cli
):
    out = tmp_path / "sweep.h5"
    proc = _start_and_wait_for_a_chunk(out)
    try:
        # the identical command, and one with another seed: both refused, nothing touched
        for extra in ([], ["--seed", "6"]):
            r = subprocess.run(
                [*VALVECTL, *SIM, *extra, "--out", str(out)],
                capture_output=True,
                text=True,
                timeout=120,
            )
            assert r.returncode == 1, r.stderr
            assert "another run is writing this output" in r.stderr
            assert f"pid {proc.pid}" in r.stderr and "sweep.h5" in r.stderr
            assert "internal error" not in r.stderr
            assert proc.poll() is None  # the first run goes on
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        proc.stderr.close()
    assert lock_path(out).exists() and not out.exists()  # the dead run's lock stays ...
    code, _, err = invoke_cli(*SIM, "--out", out)  # ... and is taken over
    assert code == 0, err
    assert "reused" in err
    assert not lock_path(out).exists() and not checkpoint_dir(out).exists()
    plain = tmp_path / "plain.h5"
    assert invoke_cli(*SIM, "--no-checkpoint", "--out", plain)[0] == 0
    np.testing.assert_array_equal(read_t_wait(out), read_t_wait(plain))


def _interrupted(invoke_cli, monkeypatch, interrupt_after, out, *args, n=2):
    import valvectl.sim.ensemble as ens

    real = interrupt_after(ens, "run_chunk", n)
    code, _, err = invoke_cli(*SMALL, *args, "--out", out)
    assert code == 130, err
    monkeypatch.setattr(ens, "run_chunk", real)


def test_chunk_of_another_seed_in_the_folder_is_recomputed(
    invoke_cli, tmp_path, monkeypatch, interrupt_after
):
    """The race of two seeds left seed-1 chunks in the seed-2 folder; each chunk carries
    its key now, so the seed-2 resume recomputes them."""
    a, b = tmp_path / "a.h5", tmp_path / "b.h5"
    _interrupted(invoke_cli, monkeypatch, interrupt_after, a, "--seed", "1", n=3)
    _interrupted(invoke_cli, monkeypatch, interrupt_after, b, "--seed", "2", n=1)
    for p in checkpoint_dir(a).glob("chunk-*.npz"):  # seed-1 chunks into seed 2's folder
        target = checkpoint_dir(b) / p.name
        if not target.exists():
            target.write_bytes(p.read_bytes())
    code, _, err = invoke_cli(*SMALL, "--seed", "2", "--out", b)
    assert code == 0, err
    assert "checkpoint chunk of other parameters" in err
    assert "reused 1 of 8 chunks" in err.replace("\n", " ")
    ref = tmp_path / "ref.h5"
    assert invoke_cli(*SMALL, "--seed", "2", "--no-checkpoint", "--out", ref)[0] == 0
    np.testing.assert_array_equal(read_t_wait(b), read_t_wait(ref))


def test_keyless_partial_left_by_a_killed_run_does_not_block_the_rerun(
    invoke_cli, tmp_path, monkeypatch, interrupt_after
):
    out = tmp_path / "o.h5"
    _interrupted(invoke_cli, monkeypatch, interrupt_after, out, "--seed", "3")
    (checkpoint_dir(out) / "KEY.json").unlink()  # a run killed while removing it
    code, _, err = invoke_cli(*SMALL, "--seed", "3", "--out", out)
    assert code == 0, err
    assert "starting fresh" in err
    ref = tmp_path / "ref.h5"
    assert invoke_cli(*SMALL, "--seed", "3", "--no-checkpoint", "--out", ref)[0] == 0
    np.testing.assert_array_equal(read_t_wait(out), read_t_wait(ref))
    assert not checkpoint_dir(out).exists()


def _rewrite_chunk(path: Path, arrays) -> None:
    """Replace a chunk's arrays, keeping what else it holds (key, coordinates)."""
    with np.load(path, allow_pickle=False) as z:
        keep = {k: z[k] for k in z.files if not k.startswith("a") and k != "n"}
    with open(path, "wb") as fh:
        np.savez(fh, n=np.int64(len(arrays)), **keep, **{f"a{i}": a for i, a in enumerate(arrays)})


def test_crafted_chunks_of_the_wrong_shape_are_recomputed(
    invoke_cli, tmp_path, monkeypatch, interrupt_after
):
    """Item 15: a chunk of shape (1,) filled 100 runs with its value; item 9: one of the
    wrong length was a broadcast internal error, and stayed there."""
    out = tmp_path / "o.h5"
    _interrupted(invoke_cli, monkeypatch, interrupt_after, out, "--seed", "4", n=3)
    chunks = sorted(checkpoint_dir(out).glob("chunk-*.npz"))
    assert len(chunks) == 3
    _rewrite_chunk(chunks[0], [np.array([7.0]), np.array([1])])  # shape (1,)
    _rewrite_chunk(chunks[1], [np.full(37, 7.0), np.ones(37, dtype=int)])  # wrong length
    code, _, err = invoke_cli(*SMALL, "--seed", "4", "--out", out)
    assert code == 0, err
    assert err.count("wrong shape") == 2 and "reused 1 of 8 chunks" in err.replace("\n", " ")
    ref = tmp_path / "ref.h5"
    assert invoke_cli(*SMALL, "--seed", "4", "--no-checkpoint", "--out", ref)[0] == 0
    np.testing.assert_array_equal(read_t_wait(out), read_t_wait(ref))
    assert not np.any(read_t_wait(out) == 7.0)


_HOLD = """
import sys, time
from valvectl.io.lock import output_lock
with output_lock(sys.argv[1]):
    print("locked", flush=True)
    time.sleep(60)
"""


def test_batch_video_on_a_held_out_dir_is_refused_naming_the_holder(invoke_cli, tmp_path):
    video = Path(__file__).resolve().parents[1] / "sample_data" / "video" / "leaks.avi"
    if not video.is_file():
        import pytest

        pytest.skip("sample_data/video is absent")
    out_dir = tmp_path / "batch"
    out_dir.mkdir()
    p = subprocess.Popen(
        [sys.executable, "-c", _HOLD, str(out_dir.resolve())], stdout=subprocess.PIPE, text=True
    )
    try:
        assert p.stdout.readline().strip() == "locked"
        code, _, err = invoke_cli(
            "analyze-video",
            video,
            video.with_name("everted.avi"),
            "--out-dir",
            out_dir,
            "--workers",
            "1",
        )
        assert code == 1, err
        assert "another run is writing this output" in err and f"pid {p.pid}" in err
        assert list(out_dir.iterdir()) == []
    finally:
        p.kill()
        p.wait()
        p.stdout.close()
