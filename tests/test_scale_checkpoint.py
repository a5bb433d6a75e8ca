"""Checkpoints: a killed or interrupted sweep leaves no output, the rerun resumes and gives
exactly the numbers of an uninterrupted run; a changed parameter starts fresh."""

from __future__ import annotations

import signal
import subprocess
import time

import h5py
import numpy as np
import pytest
from _procs import SIM, VALVECTL, read_t_wait

from valvectl.errors import ConfigError
from valvectl.scale.checkpoint import ChunkCheckpoint, checkpoint_dir, checkpointed
from valvectl.scale.executors import local_executor
from valvectl.sim.ensemble import Chunk


def _cli(*args, **kw) -> subprocess.CompletedProcess:
    return subprocess.run(
        [*VALVECTL, *map(str, args)], capture_output=True, text=True, timeout=120, **kw
    )


def test_sigkill_mid_run_then_resume_equals_plain_and_dask(tmp_path, invoke_cli):
    out = tmp_path / "sweep.h5"
    part = checkpoint_dir(out)
    proc = subprocess.Popen(
        [*VALVECTL, "-q", *SIM, "--out", str(out)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    t0 = time.monotonic()
    while not (part.is_dir() and any(part.glob("chunk-*.npz"))):
        assert proc.poll() is None, proc.stderr.read().decode()
        assert time.monotonic() - t0 < 60, "no chunk checkpointed within 60 s"
        time.sleep(0.01)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    proc.stderr.close()
    assert proc.returncode == -signal.SIGKILL
    assert not out.exists()  # nothing at the output path
    # no stray temporaries (the dead run's output lock stays: the next run takes it over)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([part.name, ".sweep.h5.lock"])
    n_done = len(list(part.glob("chunk-*.npz")))
    assert 1 <= n_done < 24

    code, _, err = invoke_cli(*SIM, "--out", out)  # the same command again
    assert code == 0, err
    assert f"reused {n_done} of 24 chunks" in err.replace("\n", " ")
    assert not part.exists()  # removed after the output
    resumed = read_t_wait(out)

    plain = tmp_path / "plain.h5"
    assert invoke_cli(*SIM, "--no-checkpoint", "--workers", "1", "--out", plain)[0] == 0
    np.testing.assert_array_equal(resumed, read_t_wait(plain))  # exact, not approximate

    pytest.importorskip("distributed")
    dask_out = tmp_path / "dask.h5"
    r = _cli("-q", *SIM, "--scheduler", "local", "--workers", "2", "--out", dask_out)
    assert r.returncode == 0, r.stderr
    np.testing.assert_array_equal(resumed, read_t_wait(dask_out))


def test_real_sigint_while_the_kernel_runs(tmp_path, invoke_cli):
    """Ctrl-C lands inside compiled code (numba reports it as a SystemError): still a
    clean interrupt, exit 130, the checkpoint kept, and the rerun resumes."""
    out = tmp_path / "sweep.h5"
    part = checkpoint_dir(out)
    proc = subprocess.Popen(
        [*VALVECTL, *SIM, "--out", str(out)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    t0 = time.monotonic()
    while not (part.is_dir() and any(part.glob("chunk-*.npz"))):
        assert proc.poll() is None, proc.stderr.read()
        assert time.monotonic() - t0 < 60, "no chunk checkpointed within 60 s"
        time.sleep(0.01)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "internal error" not in err and "chunks kept in" in err
    assert not out.exists()
    code, _, err = invoke_cli(*SIM, "--out", out)
    assert code == 0 and "reused" in err


def test_ctrl_c_keeps_finished_chunks_and_resume_matches(
    invoke_cli, tmp_path, monkeypatch, interrupt_after
):
    import valvectl.sim.ensemble as ens

    args = [
        "simulate",
        "--u0",
        "0.28,0.3",
        "--n-runs",
        "400",
        "--chunk-runs",
        "100",
        "--t-max",
        "40",
        "--seed",
        "2",
    ]
    out = tmp_path / "o.h5"
    real = interrupt_after(ens, "run_chunk", 3)
    code, _, err = invoke_cli(*args, "--out", out)
    assert code == 130 and "3 of 8 chunks kept" in err
    assert not out.exists()
    assert len(list(checkpoint_dir(out).glob("chunk-*.npz"))) == 3
    monkeypatch.setattr(ens, "run_chunk", real)
    code, _, err = invoke_cli(*args, "--out", out)
    assert code == 0 and "reused 3 of 8 chunks" in err
    ref = tmp_path / "ref.h5"
    assert invoke_cli(*args, "--no-checkpoint", "--out", ref)[0] == 0
    np.testing.assert_array_equal(read_t_wait(out), read_t_wait(ref))


def test_changed_parameter_discards_the_old_checkpoint(
    invoke_cli, tmp_path, monkeypatch, interrupt_after
):
    import valvectl.sim.ensemble as ens

    args = ["simulate", "--u0", "0.29", "--n-runs", "200", "--chunk-runs", "100", "--t-max", "30"]
    out = tmp_path / "o.h5"
    real = interrupt_after(ens, "run_chunk")
    assert invoke_cli(*args, "--seed", "1", "--out", out)[0] == 130
    monkeypatch.setattr(ens, "run_chunk", real)
    code, _, err = invoke_cli(*args, "--seed", "2", "--out", out)  # another seed
    assert code == 0
    assert "removed, starting fresh" in err and "reused" not in err
    ref = tmp_path / "ref.h5"
    assert invoke_cli(*args, "--seed", "2", "--no-checkpoint", "--out", ref)[0] == 0
    np.testing.assert_array_equal(read_t_wait(out), read_t_wait(ref))


def test_foreign_folder_at_checkpoint_path_is_refused(invoke_cli, tmp_path):
    out = tmp_path / "o.h5"
    part = checkpoint_dir(out)
    part.mkdir()
    (part / "thesis.tex").write_text("precious")
    code, _, err = invoke_cli("simulate", "--u0", "0.29", "--n-runs", "10", "--out", out)
    assert code == 2 and "not a valvectl checkpoint" in err
    assert (part / "thesis.tex").read_text() == "precious"
    assert not out.exists()


def test_checkpoint_key_and_roundtrip(tmp_path, monkeypatch):
    monkeypatch.setenv("VALVECTL_CHECKPOINT_AFTER", "0")  # every chunk saved at once
    out = tmp_path / "x.h5"
    ck = ChunkCheckpoint(out, "simulate", {"seed": 0, "u0": [0.29]}).open()
    assert ChunkCheckpoint(out, "simulate", {"seed": 0, "u0": [0.29]}).key == ck.key
    assert ChunkCheckpoint(out, "simulate", {"seed": 1, "u0": [0.29]}).key != ck.key
    assert ChunkCheckpoint(out, "spike-scan", {"seed": 0, "u0": [0.29]}).key != ck.key
    c = Chunk(0, 0, 3)
    ck.save(c, (np.array([1.0, np.inf, 2.5]), np.array([1, 2, 3], dtype=np.int64)))
    tw, st = ck.load(c)
    np.testing.assert_array_equal(tw, [1.0, np.inf, 2.5])
    assert st.dtype == np.int64
    assert ck.load(Chunk(0, 3, 6)) is None
    # a wrapped executor yields the saved chunk and computes only the other one
    ran = []

    def func(job, chunk):
        ran.append(chunk)
        return (np.zeros(chunk.r1 - chunk.r0), np.zeros(chunk.r1 - chunk.r0, np.int64))

    got = dict(checkpointed(local_executor(1), ck)(func, None, [c, Chunk(0, 3, 6)]))
    assert ran == [Chunk(0, 3, 6)] and ck.reused == 1 and ck.finished() == 2
    np.testing.assert_array_equal(got[c][0], tw)
    ck.remove()
    assert not ck.dir.exists()


def test_chunks_are_written_only_after_the_first_seconds_or_on_an_interrupt(tmp_path, monkeypatch):
    import valvectl.scale.checkpoint as cp

    clock = [100.0]
    monkeypatch.setattr(cp.time, "monotonic", lambda: clock[0])
    monkeypatch.delenv(cp.CHECKPOINT_AFTER_ENV, raising=False)
    chunks = [Chunk(0, 3 * k, 3 * k + 3) for k in range(4)]

    def func(job, chunk):
        clock[0] += 1.0  # each chunk takes a second
        if job == "interrupt" and chunk.r0 == 6:
            raise KeyboardInterrupt
        return (np.full(3, float(chunk.r0)),)

    def sweep(job, name):
        ck = ChunkCheckpoint(tmp_path / name, "simulate", {}).open()
        seen = []
        try:
            for _c, _ in checkpointed(local_executor(1), ck)(func, job, chunks):
                seen.append(ck.finished())
        except KeyboardInterrupt:
            seen.append("interrupted")
        return ck, seen

    # nothing written during the first 3 s; at 3 s the held-back chunks, then each one
    ck, seen = sweep(None, "a.h5")
    assert seen == [0, 0, 3, 4] and ck.saved == 4
    # a sweep shorter than that writes none
    monkeypatch.setenv(cp.CHECKPOINT_AFTER_ENV, "10")
    ck, seen = sweep(None, "b.h5")
    assert seen == [0, 0, 0, 0] and ck.finished() == 0
    # an interrupt writes the held-back chunks at once (and they resume)
    ck, seen = sweep("interrupt", "c.h5")
    assert seen == [0, 0, "interrupted"] and ck.finished() == 2
    assert ck.load(chunks[1])[0].tolist() == [3.0] * 3
    # the consumer stopping early (its own Ctrl-C) likewise
    ck = ChunkCheckpoint(tmp_path / "d.h5", "simulate", {}).open()
    it = checkpointed(local_executor(1), ck)(func, None, chunks)
    next(it)
    it.close()
    assert ck.finished() == 1


def test_checkpoint_path_that_is_a_file_is_refused(tmp_path):
    out = tmp_path / "x.h5"
    checkpoint_dir(out).write_text("x")
    with pytest.raises(ConfigError):
        ChunkCheckpoint(out, "simulate", {}).open()


def test_spike_scan_resumes(invoke_cli, tmp_path, monkeypatch, interrupt_after):
    import valvectl.sim.spike as spike

    args = [
        "spike-scan",
        "--u0",
        "0.2:0.28:5",
        "--chunk-u0",
        "2",
        "--tol",
        "1e-3",
        "--t-max",
        "40",
        "--grid",
        "0,1",
    ]
    out = tmp_path / "s.h5"
    real = interrupt_after(spike, "run_spike_block")
    assert invoke_cli(*args, "--out", out)[0] == 130
    assert not out.exists()
    monkeypatch.setattr(spike, "run_spike_block", real)
    code, _, err = invoke_cli(*args, "--out", out)
    assert code == 0 and "reused 1 of 3 pieces" in err
    ref = tmp_path / "r.h5"
    assert invoke_cli(*args, "--no-checkpoint", "--out", ref)[0] == 0
    with h5py.File(out) as a, h5py.File(ref) as b:
        for k in ("delta_c", "t_wait"):
            np.testing.assert_array_equal(a[f"spike/{k}"][:], b[f"spike/{k}"][:])
    assert not checkpoint_dir(out).exists()


@pytest.mark.parametrize("value", ["abc", "nan", "-1", "inf"])
def test_a_bad_checkpoint_after_variable_is_a_config_error(monkeypatch, value):
    from valvectl.scale.checkpoint import CHECKPOINT_AFTER_ENV, checkpoint_after

    monkeypatch.setenv(CHECKPOINT_AFTER_ENV, value)
    with pytest.raises(ConfigError, match=CHECKPOINT_AFTER_ENV):
        checkpoint_after()
    monkeypatch.setenv(CHECKPOINT_AFTER_ENV, "0.5")
    assert checkpoint_after() == 0.5
