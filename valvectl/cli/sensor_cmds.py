"""Sensor commands: ``ingest``, ``fit-c``, ``noise`` and ``synth logs``.

Thin shell: read files (``valvectl.io``), call the pure core
(``valvectl.sensors``, ``valvectl.fit.contraction``), write HDF5 through
``h5_output``, print a one-line summary on stderr or JSON on stdout.
"""

from __future__ import annotations

import math
from pathlib import Path

import typer

from valvectl.cli._common import emit_json, info, progress, synth_app, warn
from valvectl.errors import ConfigError, DataError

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

    from valvectl.io.h5 import h5_output, put_table, set_attrs
    from valvectl.io.logs import read_logs
    from valvectl.provenance import Provenance
    from valvectl.sensors.pipeline import ingest_logs
    from valvectl.sensors.rig import load_rig

    def put(group, name, data, *, units, compress=True, **attrs):
        # floats (noisy, barely compressible) uncompressed; masks and indices with lzf
        # (gzip costs ~2 s on a one-hour 1 kHz record)
        kw = {} if data.dtype.kind == "f" else {"compression": "lzf", "shuffle": True}
        ds = group.create_dataset(name, data=data, **kw)
        ds.attrs["units"] = units
        set_attrs(ds, attrs)
        return ds

    seen: dict[Path, Path] = {}
    for lg in logs:
        key = lg.resolve()
        if key in seen:
            raise ConfigError(f"the same log is given twice ({seen[key]} and {lg}): one "
                              "recording's files are each given once, in order", path=lg)
        seen[key] = lg
    rg = load_rig(rig)
    with progress(5, "ingest") as advance:
        files = read_logs(logs)
        advance(1)
        res = ingest_logs(files, rg, progress=advance)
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
            # HDF5 strings cannot hold NUL: written as the 4 characters \x00
            "text": np.asarray([str(x).replace("\x00", "\\x00") for x in rj["text"]],
                               dtype=object),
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
                 "zero_p_Pa": res.zero_p, "zero_Q_mL_s": res.zero_Q,
                 "zero_p_se_Pa": res.zero_p_se, "zero_Q_se_mL_s": res.zero_Q_se, "sync": res.sync,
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
    "Writes KIND.log, KIND.truth.csv.gz (per well-formed line: line_number, t_s, "
    "t_since_trigger_s, segment, p_Pa, Q_mL_s, clipped), KIND.truth.json (scalars: C, "
    "p*, Q*, p_break, ...), rig.toml and SHA256SUMS.\n\n"
    "Example: valvectl synth logs --out sample_data/logs --seed 0 --rate 25"
)

_DEFAULT_RIG = Path(__file__).resolve().parents[2] / "configs" / "rig.toml"


def synth_logs(
    out: Path = typer.Option(..., "--out", help="Output folder."),
    seed: int = typer.Option(0, "--seed"),
    kind: list[str] = typer.Option(None, "--kind", help="Scenario(s) (repeatable); "
                                   "default: all of rigid, soft_ramp, noisy_ramp, spikes, "
                                   "split."),
    rig: Path = typer.Option(None, "--rig", help="Rig TOML (default: configs/rig.toml)."),
    rate: float = typer.Option(50.0, "--rate", help="Sample rate, Hz."),
    duration_scale: float = typer.Option(1.0, "--duration-scale",
                                         help="Scale every scenario's duration."),
    clean: bool = typer.Option(False, "--clean", help="No damage (clean logs)."),
    exact: bool = typer.Option(False, "--exact-form",
                               help="Use the SI's exact (r_o/r_b)^4 form, not Eq. 1."),
) -> None:
    from valvectl.sensors.rig import load_rig
    from valvectl.synth.logs import KINDS

    kinds = list(kind) if kind else list(KINDS)
    for k in kinds:
        if k not in KINDS:
            raise ConfigError(f"option --kind = {k!r}: expected one of {', '.join(KINDS)}")
    if not 0 <= seed < 2**63:
        raise ConfigError(f"option --seed = {seed}: expected 0 <= seed < 2**63")
    if not (rate > 0 and math.isfinite(rate)):
        raise ConfigError(f"option --rate = {rate}: expected a positive number (Hz)")
    if not (math.isfinite(duration_scale) and duration_scale >= SYNTH_MIN_SCALE):
        raise ConfigError(f"option --duration-scale = {duration_scale}: expected a number "
                          f">= {SYNTH_MIN_SCALE:g} (the scenarios' ramps start at 2 s and "
                          "their events need a few seconds)")
    if rate * duration_scale < SYNTH_MIN_RATE_SCALE:
        raise ConfigError(f"options --rate {rate:g} x --duration-scale {duration_scale:g} "
                          f"= {rate * duration_scale:g}: expected >= "
                          f"{SYNTH_MIN_RATE_SCALE:g} (too few samples per scenario to place "
                          "the damage and events)")
    longest = rate * SYNTH_LONGEST_S * duration_scale
    if longest > SYNTH_MAX_SAMPLES:
        raise ConfigError(f"options --rate {rate:g} x --duration-scale {duration_scale:g}: "
                          f"{longest:.3g} samples in the longest scenario; expected at most "
                          f"{SYNTH_MAX_SAMPLES:,} (~1 GB of memory per million)")
    if out.exists() and not out.is_dir():
        raise ConfigError("option --out: exists and is not a folder", path=out)
    if rig is not None:
        rg = load_rig(rig)
        rig_text = Path(rig).read_text()
    elif _DEFAULT_RIG.is_file():  # a source checkout: configs/rig.toml
        rg = load_rig(_DEFAULT_RIG)
        rig_text = _DEFAULT_RIG.read_text()
    else:  # an installed package: the same rig, embedded
        import tomllib

        from valvectl.sensors.rig import rig_from_mapping
        from valvectl.synth.logs import DEFAULT_RIG_TOML

        rig_text = DEFAULT_RIG_TOML
        rg = rig_from_mapping(tomllib.loads(rig_text), path="(built-in rig)")
    # a failure from here on (disk full, ...) removes what this run created: folders
    # and files that did not exist before (files it replaced cannot be restored)
    created_dirs = [d for d in (out, *out.parents) if not d.exists()]
    new_files: list[Path] = []
    try:
        out.mkdir(parents=True, exist_ok=True)
        _synth_logs_write(out, kinds, rg, rig_text, seed, rate, duration_scale, clean,
                          exact, new_files)
    except BaseException:
        for f in new_files:
            f.unlink(missing_ok=True)
        for d in created_dirs:
            try:
                d.rmdir()
            except OSError:
                break
        raise


#: synth logs limits: the shortest duration scale and rate x scale every scenario works
#: at (ramps start at 2 s; the damage needs a few dozen lines), and the largest log
SYNTH_MIN_SCALE = 0.1
SYNTH_MIN_RATE_SCALE = 0.5
SYNTH_LONGEST_S = 110.0  # spikes (~108 s) at --duration-scale 1
SYNTH_MAX_SAMPLES = 4_000_000  # one hour at 1 kHz fits


def _synth_logs_write(out, kinds, rg, rig_text, seed, rate, duration_scale, clean, exact,
                      new_files) -> None:
    import gzip

    from valvectl.io.atomic import write_bytes_atomic, write_text_atomic
    from valvectl.provenance import sha256_file
    from valvectl.synth.logs import Damage, make_kind, truth_csv, truth_json

    def track(name: str) -> Path:
        p = out / name
        if not p.exists():
            new_files.append(p)
        return p

    written = []
    write_text_atomic(track("rig.toml"), rig_text)
    written.append("rig.toml")
    for k in kinds:
        for stem, data, tab, tr in make_kind(k, rg, seed, rate_hz=rate,
                                             duration_scale=duration_scale,
                                             damage=Damage.none() if clean else None,
                                             exact=exact):
            write_bytes_atomic(track(f"{stem}.log"), data)
            meta = tab.pop("meta")
            # gzip with mtime 0: byte-identical for the same seed (checksums)
            write_bytes_atomic(track(f"{stem}.truth.csv.gz"),
                               gzip.compress(truth_csv(tab).encode(), mtime=0))
            write_text_atomic(track(f"{stem}.truth.json"), truth_json(tr, {
                "kind": k, "seed": seed, "rate_hz": rate, "duration_scale": duration_scale,
                "damaged": not clean, "log": f"{stem}.log", "rig": "rig.toml",
                "n_well_formed": len(tab["line_number"]), **meta,
                "command": f"valvectl synth logs --out DIR --seed {seed} --kind {k} "
                           f"--rate {rate:g} --duration-scale {duration_scale:g}"
                           + (" --clean" if clean else "")}))
            written += [f"{stem}.log", f"{stem}.truth.csv.gz", f"{stem}.truth.json"]
            info(f"{out / (stem + '.log')}: {len(data)} bytes, "
                 f"{len(tab['line_number'])} well-formed data lines")
    lines = [f"{sha256_file(out / n)}  {n}" for n in sorted(written)]
    write_text_atomic(track("SHA256SUMS"), "\n".join(lines) + "\n")


# --------------------------------------------------------------------------- fit-c
_FITC_HELP = (
    "Split the p-Q record into branches (forward, impinging, everted, coaptation and its "
    "sub-branches) and fit Eq. 1, Q = sqrt(2) C S sqrt(|p|/rho), per branch with a 95% "
    "block-jackknife interval (C S for coaptation), the buckling point (p*, Q*), p_break, "
    "the Seide pressure p_s, the Gorlin EOA, and p_bar, Q_bar for Fig. 3c.\n\n"
    "Example: valvectl fit-c build/rigid_sensors.h5 --cone configs/cone_rigid.toml --json"
)


def _read_sensors(path: Path):
    import numpy as np

    from valvectl.io.h5 import open_h5

    f = open_h5(path, require=["sensors/t", "sensors/p", "sensors/Q"],
                what="valvectl ingest output")
    import h5py

    try:  # damaged files fail in h5py with OSError/RuntimeError/KeyError at any access
        with f:
            names = ["t", "p", "Q"] + (["clipped"] if "sensors/clipped" in f else [])
            for name in names:
                ds = f[f"sensors/{name}"]
                if not isinstance(ds, h5py.Dataset) or ds.dtype.kind not in "fiub":
                    raise DataError(f"/sensors/{name} must be a numeric dataset", path=path)
            t = np.asarray(f["sensors/t"][()], float)
            p = np.asarray(f["sensors/p"][()], float)
            Q = np.asarray(f["sensors/Q"][()], float)
            clip = (np.asarray(f["sensors/clipped"][()], bool) if "sensors/clipped" in f
                    else np.zeros(t.size, bool))
            a = f["sensors"].attrs
            zse = (float(a.get("zero_p_se_Pa", 0.0)), float(a.get("zero_Q_se_mL_s", 0.0)))
    except (OSError, RuntimeError, KeyError, ValueError, TypeError) as exc:
        msg = str(exc).splitlines()[0][:160] if str(exc) else ""
        raise DataError(f"damaged or unexpected /sensors data ({exc.__class__.__name__}: "
                        f"{msg})", path=path) from None
    if not (t.ndim == p.ndim == Q.ndim == 1 and t.size == p.size == Q.size == clip.size):
        raise DataError("/sensors/t, p, Q, clipped must be 1-D and of equal length",
                        path=path)
    if t.size < 3:
        raise DataError(f"only {t.size} samples in /sensors", path=path)
    return t, p, Q, clip, zse


def _num(x):
    if x is None:
        return None
    x = float(x)
    return None if math.isnan(x) else x


def fit_c(
    sensors: Path = typer.Argument(..., help="Output of `valvectl ingest`."),
    cone: Path = typer.Option(..., "--cone", help="Cone TOML (geometry, material, fluid)."),
    out: Path = typer.Option(None, "--out", help="Write branches, fits and p_bar, Q_bar."),
    json_out: bool = typer.Option(False, "--json", help="Print results as one JSON object."),
    exact: bool = typer.Option(False, "--exact-form",
                               help="SI's exact form with the (r_o/r_b)^4 term."),
    seide_form: str = typer.Option("as_written", "--seide-form",
                                   help="as_written (759 Pa for the alpha=20 cone) | "
                                   "annulus (242) | annulus_nu0 (209); docs/sensors.md."),
    area_mm2: float = typer.Option(None, "--area-mm2",
                                   help="Orifice area S for C (default: pi r_o^2 of the cone)."),
    window_s: float = typer.Option(0.1, "--window-s", help="Jump-detection window, s."),
    jump_log: float = typer.Option(0.25, "--jump-log",
                                   help="Jump threshold on log conductance (0.25 = 28%)."),
    p_floor: float = typer.Option(2.0, "--p-floor", help="|p| below this is rest, Pa."),
    q_floor: float = typer.Option(0.3, "--q-floor", help="|Q| below this is rest, mL/s."),
    n_blocks: int = typer.Option(20, "--n-blocks", help="Jackknife blocks per branch."),
) -> None:
    import numpy as np

    from valvectl.config import load_cone
    from valvectl.fit.contraction import fit_branch, rescale
    from valvectl.fit.seide import SEIDE_FORMS, seide_from_cone
    from valvectl.sensors.branches import segment_branches

    seide_form = {"written": "as_written"}.get(seide_form, seide_form)
    if seide_form not in SEIDE_FORMS:
        raise ConfigError(f"option --seide-form = {seide_form!r}: expected one of "
                          f"{', '.join(SEIDE_FORMS)}")
    for name, v in (("--window-s", window_s), ("--jump-log", jump_log)):
        if not v > 0:
            raise ConfigError(f"option {name} = {v}: expected > 0")
    if n_blocks < 3:
        raise ConfigError(f"option --n-blocks = {n_blocks}: expected >= 3")
    cn = load_cone(cone)
    t, p, Q, clip, zero_se = _read_sensors(sensors)
    g = cn.geometry
    S = area_mm2 if area_mm2 is not None else math.pi * g.r_o_mm**2
    if not S > 0:
        raise ConfigError(f"option --area-mm2 = {area_mm2}: expected > 0")
    rho = cn.fluid.rho_kg_m3
    br = segment_branches(t, p, Q, valid=~clip, rigid=g.rigid, p_floor=p_floor,
                          q_floor=q_floor, window_s=window_s, jump_log=jump_log)
    fits = {}
    for name in br.names:
        if name == "transition":
            continue
        m = br.mask(name)
        if m.sum() < 10:
            if m.any():
                warn(f"branch {name}: only {int(m.sum())} samples, not fitted")
            continue
        fits[name] = fit_branch(t[m], p[m], Q[m], S_mm2=S, rho_kg_m3=rho, name=name,
                                exact=exact, r_b_mm=g.r_b_mm, n_blocks=n_blocks,
                                zero_se=zero_se)
    if not fits:
        raise DataError("no p-Q branch with enough samples (|p| > p_floor, |Q| > q_floor)",
                        path=sensors)
    variants = {f: seide_from_cone(cn, f) for f in SEIDE_FORMS}
    p_s = None if g.rigid else variants[seide_form]
    cs = np.full(t.size, np.nan)
    for name, fb in fits.items():
        cs[br.mask(name)] = fb.CS_mm2
    res = {
        "branches": {n: {"C": fb.C, "C_lo": fb.C_lo, "C_hi": fb.C_hi, "n": fb.n,
                         "CS_mm2": fb.CS_mm2, "CS_lo_mm2": fb.CS_lo_mm2,
                         "CS_hi_mm2": fb.CS_hi_mm2, "EOA_cm2": _num(fb.EOA_cm2),
                         "EOA_window_s": [fb.t_start, fb.t_end],
                         "C_is_apparent": n.startswith("coaptation"),
                         "p_range_Pa": [fb.p_min, fb.p_max]}
                     for n, fb in fits.items()},
        "p_star": _num(br.p_star), "Q_star": _num(br.Q_star), "t_star": _num(br.t_star),
        "p_spike": _num(br.p_spike), "p_break": _num(br.p_break),
        "Q_break": _num(br.Q_break), "t_break": _num(br.t_break),
        "p_s": p_s, "p_s_form": seide_form, "p_s_variants": None if g.rigid else variants,
        "S_mm2": S, "exact_form": exact,
        "jumps": [{k: (_num(v) if isinstance(v, float) else v) for k, v in j.items()}
                  for j in br.jumps],
    }
    if p_s is not None and br.p_star is not None and "impinging" in fits:
        pb, qb = rescale(np.array([br.p_star]), np.array([br.Q_star]), p_s=p_s,
                         CS_mm2=fits["impinging"].CS_mm2, rho_kg_m3=rho)
        res["p_star_bar"], res["Q_star_bar"] = float(pb[0]), float(qb[0])
    if out is not None:
        from valvectl.io.h5 import h5_output, put, put_table, set_attrs
        from valvectl.provenance import Provenance

        cfg = {"cone": cn, "exact_form": exact, "seide_form": seide_form, "S_mm2": S,
               "window_s": window_s, "jump_log": jump_log, "p_floor": p_floor,
               "q_floor": q_floor, "n_blocks": n_blocks}
        with h5_output(out, Provenance.build(cfg, [sensors, cone])) as f:
            gq = f.create_group("pq")
            put(gq, "t", t, units="s", compress=True)
            put(gq, "p", p, units="Pa", compress=True)
            put(gq, "Q", Q, units="mL/s", compress=True)
            put(gq, "branch", br.label.astype(np.int16), units="1", compress=True,
                description="index into attribute branch_names; -1 = rest/clipped")
            if p_s is not None:
                pbar, qbar = rescale(p, Q, p_s=p_s, CS_mm2=cs, rho_kg_m3=rho)
                put(gq, "p_bar", pbar, units="1", compress=True)
                put(gq, "Q_bar", qbar, units="1", compress=True,
                    description="Q sqrt(rho/p_s)/(sqrt(2) C S) with each branch's C S")
            names = list(fits)
            put_table(gq, "fits", {
                "branch": np.asarray(names, dtype=object),
                **{k: np.asarray([getattr(fits[n], k) for n in names], dtype=float)
                   for k in ("C", "C_lo", "C_hi", "CS_mm2", "CS_lo_mm2", "CS_hi_mm2",
                             "EOA_cm2", "t_start", "t_end")},
                "n": np.asarray([fits[n].n for n in names], dtype=np.int64)},
                units={"branch": "1", "C": "1", "C_lo": "1", "C_hi": "1",
                       "CS_mm2": "mm^2", "CS_lo_mm2": "mm^2", "CS_hi_mm2": "mm^2",
                       "EOA_cm2": "cm^2", "t_start": "s", "t_end": "s", "n": "1"})
            js = br.jumps
            put_table(gq, "jumps", {
                "t": np.asarray([j["t"] for j in js], dtype=float),
                "from": np.asarray([j["from"] for j in js], dtype=object),
                "to": np.asarray([j["to"] for j in js], dtype=object),
                **{k: np.asarray([j[k] for j in js], dtype=float)
                   for k in ("p_before", "Q_before", "p_after", "Q_after", "p_spike")}},
                units={"t": "s", "from": "1", "to": "1", "p_before": "Pa",
                       "Q_before": "mL/s", "p_after": "Pa", "Q_after": "mL/s",
                       "p_spike": "Pa"})
            set_attrs(gq, {"branch_names": br.names, "p_star_Pa": br.p_star,
                           "Q_star_mL_s": br.Q_star, "t_star_s": br.t_star,
                           "p_break_Pa": br.p_break, "p_s_Pa": p_s,
                           "p_s_form": seide_form, "S_mm2": S, "exact_form": exact,
                           "results": res})
    if json_out:
        emit_json(res)
    else:
        import sys

        w = sys.stderr.write
        w(f"{'branch':<14}{'n':>7}{'C':>9}{'95% interval':>20}{'C S mm^2':>11}"
          f"{'EOA cm^2':>10}\n")
        for n, fb in fits.items():
            w(f"{n:<14}{fb.n:>7}{fb.C:>9.4f}   [{fb.C_lo:.4f}, {fb.C_hi:.4f}]"
              f"{fb.CS_mm2:>11.2f}{fb.EOA_cm2:>10.3f}\n")
        if br.p_star is not None:
            w(f"buckling at t = {br.t_star:.3f} s: p* = {br.p_star:.1f} Pa, "
              f"Q* = {br.Q_star:.2f} mL/s (spike {br.p_spike:.1f} Pa)\n")
        if br.p_break is not None:
            w(f"breakdown at t = {br.t_break:.3f} s: p_break = {br.p_break:.1f} Pa\n")
        if p_s is not None:
            w(f"Seide p_s = {p_s:.1f} Pa ({seide_form}; as_written "
              f"{variants['as_written']:.0f}, annulus {variants['annulus']:.0f}, "
              f"annulus_nu0 {variants['annulus_nu0']:.0f})\n")


# --------------------------------------------------------------------------- noise
_NOISE_HELP = (
    "Flow-noise RMS (relative to the mean) and correlation time in a steady window, and "
    "with --cone the simulator's units (U0 = u0/(omega L), u0 = Q/(pi r_b^2), tau_c in "
    "omega t), so that `simulate --sigma --tau-c` can be driven by measured noise.\n\n"
    "Example: valvectl noise build/spikes.h5 --window 1.6:2.9 --cone "
    "configs/cone_alpha20.toml --json"
)


def noise(
    sensors: Path = typer.Argument(..., help="Output of `valvectl ingest`."),
    window: str = typer.Option(..., "--window", help="A:B, seconds on /sensors/t."),
    cone: Path = typer.Option(None, "--cone", help="Cone TOML for dimensionless units."),
    json_out: bool = typer.Option(False, "--json"),
    no_detrend: bool = typer.Option(False, "--no-detrend",
                                    help="Keep a linear trend in the fluctuations."),
) -> None:
    from valvectl.sensors.noise import dimensionless, flow_noise

    parts = window.split(":")
    try:
        if len(parts) != 2:
            raise ValueError
        a, b = float(parts[0]), float(parts[1])
        if not (math.isfinite(a) and math.isfinite(b) and b > a):
            raise ValueError
    except ValueError:
        raise ConfigError(f"option --window = {window!r}: expected A:B seconds with B > A"
                          ) from None
    cn = None
    if cone is not None:
        from valvectl.config import load_cone

        cn = load_cone(cone)
    t, p, Q, clip, _ = _read_sensors(sensors)
    sel = (t >= a) & (t <= b)
    if sel.sum() < 10:
        raise DataError(f"window {a}:{b} s holds {int(sel.sum())} samples (record spans "
                        f"{t[0]:.3f}..{t[-1]:.3f} s); need at least 10", path=sensors)
    if (sel & clip).any():
        warn(f"{int((sel & clip).sum())} clipped samples in the window left out")
        sel &= ~clip
    st = flow_noise(t[sel], Q[sel], detrend=not no_detrend)
    st["window"] = [a, b]
    st["p_mean"] = float(p[sel].mean())
    if cn is not None:
        from valvectl.fit.seide import omega_from_cone

        st.update(dimensionless(st, omega=omega_from_cone(cn), r_b_mm=cn.geometry.r_b_mm,
                                length_mm=cn.geometry.length_mm))
    st = {k: (_num(v) if isinstance(v, float) else v) for k, v in st.items()}
    if json_out:
        emit_json(st)
    else:
        import sys

        msg = (f"window {a}:{b} s, {st['n']} samples: Q = {st['Q_mean']:.3f} mL/s, "
               f"RMS {st['Q_std']:.3f} mL/s (sigma_rel {st['sigma_rel']:.4f}), "
               f"tau_c {st['tau_c_s']:.4f} s (1/e: {st['tau_1e_s']})")
        if cn is not None:
            msg += (f"; U0 = {st['U0']:.4f}, tau_c = {st['tau_c']:.4f} (omega "
                    f"{st['omega']:.3f} /s)")
        sys.stderr.write(msg + "\n")


def register(app: typer.Typer) -> None:
    app.command("ingest", help=_INGEST_HELP)(ingest)
    app.command("fit-c", help=_FITC_HELP)(fit_c)
    app.command("noise", help=_NOISE_HELP)(noise)
    synth_app.command("logs", help=_SYNTH_HELP)(synth_logs)
