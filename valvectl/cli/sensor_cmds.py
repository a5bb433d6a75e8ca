"""Sensor commands: ``ingest``, ``fit-c``, ``noise`` and ``synth logs``.

Thin shell: read files (``valvectl.io``), call the pure core
(``valvectl.sensors``, ``valvectl.fit.contraction``), write HDF5 through
``h5_output``, print a one-line summary on stderr or JSON on stdout.
"""

from __future__ import annotations

import math
from pathlib import Path

import typer

from valvectl.cli._common import emit_json, info, synth_app, warn
from valvectl.errors import ConfigError

_INGEST_HELP = (
    "Read Arduino serial logs (CSV text) and write calibrated, synchronised sensor data: "
    "/sensors/t (s), /sensors/p (Pa), /sensors/Q (mL/s), clipping flags, and every "
    "unused line in /sensors/rejected.\n\n"
    "Example: valvectl ingest sample_data/logs/rigid.log --rig sample_data/logs/rig.toml "
    "--out build/rigid_sensors.h5"
)


def ingest(
    logs: list[Path] = typer.Argument(..., help="Log file(s): one recording, in order; or "
                                      "separate pressure and flow logs on one clock."),
    rig: Path = typer.Option(..., "--rig", help="Rig TOML (columns, calibration)."),
    out: Path = typer.Option(..., "--out", help="Output HDF5."),
    json_out: bool = typer.Option(False, "--json", help="Print the summary as JSON."),
) -> None:
    import numpy as np

    from valvectl.io.h5 import h5_output, put, put_table, set_attrs
    from valvectl.io.logs import read_logs
    from valvectl.provenance import Provenance
    from valvectl.sensors.pipeline import ingest_logs
    from valvectl.sensors.rig import load_rig

    rg = load_rig(rig)
    files = read_logs(logs)
    res = ingest_logs(files, rg)
    prov = Provenance.build({"rig": rg.to_dict()}, [*logs, rig])
    with h5_output(out, prov) as f:
        g = f.create_group("sensors")
        put(g, "t", res.t, units="s", compress=True)
        put(g, "p", res.p, units="Pa", compress=True)
        put(g, "Q", res.Q, units="mL/s", compress=True)
        put(g, "clipped", res.clipped, units="1", compress=True,
            description="sample at 0 or full scale of the ADC on p or Q: not usable as data")
        put(g, "clipped_p", res.clipped_p, units="1", compress=True)
        put(g, "clipped_Q", res.clipped_Q, units="1", compress=True)
        put(g, "segment", res.segment.astype(np.int32), units="1", compress=True)
        put(g, "source_file", res.source_file.astype(np.int32), units="1", compress=True,
            description="index into the files attribute")
        put(g, "source_line", res.source_line, units="1", compress=True)
        rj = res.rejected
        put_table(g, "rejected", {
            "file": np.asarray(rj["file"], dtype=object),
            "line_number": np.asarray(rj["line_number"], dtype=np.int64),
            "text": np.asarray(rj["text"], dtype=object),
            "reason": np.asarray(rj["reason"], dtype=object)},
            units={"file": "1", "line_number": "1", "text": "1", "reason": "1"})
        seg = res.segments
        put_table(g, "segments", {
            "segment": np.asarray([s["segment"] for s in seg], dtype=np.int64),
            "kind": np.asarray([s["kind"] for s in seg], dtype=object),
            "file": np.asarray([s["file"] for s in seg], dtype=object),
            "first_line": np.asarray([s["first_line"] for s in seg], dtype=np.int64),
            "first_index": np.asarray([s["first_index"] for s in seg], dtype=np.int64),
            "n": np.asarray([s["n"] for s in seg], dtype=np.int64),
            "t_start": np.asarray([s["t_start"] for s in seg], dtype=float),
            "t_end": np.asarray([s["t_end"] for s in seg], dtype=float)},
            units={"segment": "1", "kind": "1", "file": "1", "first_line": "1",
                   "first_index": "1", "n": "1", "t_start": "s", "t_end": "s"})
        attrs = {"files": res.files, "n_segments": len(seg), "n_wraps": res.wraps,
                 "gaps": [[int(i), float(s)] for i, s in res.gaps],
                 "zero_p_Pa": res.zero_p, "zero_Q_mL_s": res.zero_Q, "sync": res.sync,
                 "time_zero": "camera trigger" if res.trigger_times is not None and
                 res.trigger_times.size else "first kept sample",
                 "summary": res.summary()}
        set_attrs(g, attrs)
        if res.trigger_times is not None:
            g.attrs["trigger_times"] = np.asarray(res.trigger_times, dtype=float)
        f.attrs["n_rejected"] = res.n_rejected
    if rg.trigger is not None and (res.trigger_times is None or res.trigger_times.size == 0):
        warn(f"no rising edge on trigger column {rg.trigger.column!r}: "
             "time zero is the first kept sample")
    for s in res.segments[1:]:
        warn(f"new clock segment ({s['kind']}) at {s['file']}:{s['first_line']}")
    if json_out:
        emit_json({"n_samples": int(res.t.size), "n_rejected": res.n_rejected,
                   "n_segments": len(res.segments), "n_wraps": res.wraps,
                   "n_clipped": int(res.clipped.sum()),
                   "trigger_times": None if res.trigger_times is None
                   else res.trigger_times.tolist(), "out": str(out)})
    # the one-line summary (stderr)
    import sys

    sys.stderr.write(f"ingest: {res.summary()} -> {out}\n")


# --------------------------------------------------------------------------- synth logs
_SYNTH_HELP = (
    "Synthetic Arduino logs with exact ground truth through a rig's calibration, damaged "
    "like real serial captures: rigid cone (C=0.61 impinging, 0.74 forward), soft-cone "
    "ramp with buckling and eversion (Fig. 3a), noise-injected ramp with coaptation, "
    "secondary folds and breakdown (Fig. 3b), spike sequences (SI), split p/Q files. "
    "Writes KIND.log, KIND.truth.csv, KIND.truth.json, rig.toml and SHA256SUMS.\n\n"
    "Example: valvectl synth logs --out sample_data/logs --seed 0"
)

_DEFAULT_RIG = Path(__file__).resolve().parents[2] / "configs" / "rig.toml"


def synth_logs(
    out: Path = typer.Option(..., "--out", help="Output folder."),
    seed: int = typer.Option(0, "--seed"),
    kind: list[str] = typer.Option(None, "--kind", help="Scenario(s) (repeatable); "
                                   "default: all of rigid, soft_ramp, noisy_ramp, spikes, "
                                   "split."),
    rig: Path = typer.Option(None, "--rig", help="Rig TOML [configs/rig.toml]."),
    rate: float = typer.Option(50.0, "--rate", help="Sample rate, Hz."),
    duration_scale: float = typer.Option(1.0, "--duration-scale",
                                         help="Scale every scenario's duration."),
    clean: bool = typer.Option(False, "--clean", help="No damage (clean logs)."),
    exact: bool = typer.Option(False, "--exact-form",
                               help="Use the SI's exact (r_o/r_b)^4 form, not Eq. 1."),
) -> None:
    from valvectl.io.atomic import write_bytes_atomic, write_text_atomic
    from valvectl.provenance import sha256_file
    from valvectl.sensors.rig import load_rig
    from valvectl.synth.logs import KINDS, Damage, make_kind, truth_csv, truth_json

    kinds = list(kind) if kind else list(KINDS)
    for k in kinds:
        if k not in KINDS:
            raise ConfigError(f"option --kind = {k!r}: expected one of {', '.join(KINDS)}")
    if not (rate > 0 and math.isfinite(rate)):
        raise ConfigError(f"option --rate = {rate}: expected a positive number (Hz)")
    if not duration_scale > 0:
        raise ConfigError(f"option --duration-scale = {duration_scale}: expected > 0")
    rig_path = rig or _DEFAULT_RIG
    rg = load_rig(rig_path)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    write_text_atomic(out / "rig.toml", Path(rig_path).read_text())
    written.append("rig.toml")
    for k in kinds:
        for stem, data, tab, tr in make_kind(k, rg, seed, rate_hz=rate,
                                             duration_scale=duration_scale,
                                             damage=Damage.none() if clean else None,
                                             exact=exact):
            write_bytes_atomic(out / f"{stem}.log", data)
            meta = tab.pop("meta")
            write_text_atomic(out / f"{stem}.truth.csv", truth_csv(tab))
            write_text_atomic(out / f"{stem}.truth.json", truth_json(tr, {
                "kind": k, "seed": seed, "rate_hz": rate, "duration_scale": duration_scale,
                "damaged": not clean, "log": f"{stem}.log", "rig": "rig.toml",
                "n_well_formed": len(tab["line_number"]), **meta,
                "command": f"valvectl synth logs --out {out} --seed {seed} --kind {k} "
                           f"--rate {rate:g} --duration-scale {duration_scale:g}"
                           + (" --clean" if clean else "")}))
            written += [f"{stem}.log", f"{stem}.truth.csv", f"{stem}.truth.json"]
            info(f"{out / (stem + '.log')}: {len(data)} bytes, "
                 f"{len(tab['line_number'])} well-formed data lines")
    lines = [f"{sha256_file(out / n)}  {n}" for n in sorted(written)]
    write_text_atomic(out / "SHA256SUMS", "\n".join(lines) + "\n")


def register(app: typer.Typer) -> None:
    app.command("ingest", help=_INGEST_HELP)(ingest)
    synth_app.command("logs", help=_SYNTH_HELP)(synth_logs)
