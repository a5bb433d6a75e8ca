"""The sensor family's application layer (valvectl.app.sensors) and products
(valvectl.io.sensors_h5): validation before any file is read, warnings through the
reporter, writers/readers round trip with root attributes, the one Seide formula, the
default rig shipped with the package."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from valvectl.errors import ConfigError, DataError

ROOT = Path(__file__).resolve().parents[1]
LOGS = ROOT / "sample_data" / "logs"
CONE = ROOT / "configs" / "cone_alpha20.toml"
CONE_RIGID = ROOT / "configs" / "cone_rigid.toml"


@pytest.fixture(scope="module")
def spikes_h5(tmp_path_factory):
    from valvectl.app.report import Collecting
    from valvectl.app.sensors import ingest
    from valvectl.io.sensors_h5 import write_sensors

    c = Collecting()
    r = ingest([LOGS / "spikes.log"], rig=LOGS / "rig.toml", reporter=c.reporter)
    out = tmp_path_factory.mktemp("app") / "spikes.h5"
    write_sensors(out, r.result, r.provenance(), root_attrs={"step": "sensors", "k": 3})
    return out, r, c


# ------------------------------------------------------------------ the default rig
def test_the_packaged_rig_is_the_repository_rig():
    """valvectl/data/rig.toml ships in the wheel (an installed package has no configs/);
    the repository's copies must stay the same file."""
    from valvectl.app.sensors import default_rig
    from valvectl.io.texts import read_package_text

    text = read_package_text("rig.toml")
    assert text == (ROOT / "configs" / "rig.toml").read_text()
    assert text == (LOGS / "rig.toml").read_text()  # written by `synth logs` (sample data)
    rig, text2 = default_rig()
    assert text2 == text and rig.channels.pressure.column == "p_raw"
    assert rig.trigger is not None and rig.trigger.column == "trig"


def test_synth_logs_without_rig_writes_the_packaged_rig(tmp_path):
    from valvectl.app.report import Collecting
    from valvectl.app.sensors import synth_logs
    from valvectl.io.texts import read_package_text

    c = Collecting()
    r = synth_logs(tmp_path / "s", kinds=["rigid"], rate=5, duration_scale=0.1, reporter=c.reporter)
    assert r.files == [
        "rig.toml",
        "rigid.log",
        "rigid.truth.csv.gz",
        "rigid.truth.json",
        "SHA256SUMS",
    ]
    assert (tmp_path / "s" / "rig.toml").read_text() == read_package_text("rig.toml")
    assert len(c.infos) == 1 and "rigid.log" in c.infos[0]


# ------------------------------------------------------------------------- ingest
def test_ingest_warns_through_the_reporter_and_round_trips(spikes_h5):
    from valvectl.io.sensors_h5 import read_sensors

    out, r, c = spikes_h5
    # the spike log has one run per board reset: two new segments, each said once
    assert len(c.warnings) == 2 and all("new clock segment" in w for w in c.warnings)
    rec = read_sensors(out)
    np.testing.assert_array_equal(rec.t, r.result.t)
    np.testing.assert_array_equal(rec.Q, r.result.Q)
    np.testing.assert_array_equal(rec.segment, r.result.segment)
    np.testing.assert_array_equal(rec.clipped, r.result.clipped)
    assert rec.zero_se == (r.result.zero_p_se, r.result.zero_Q_se)
    assert sorted(np.unique(rec.segment)) == [0, 1, 2]
    with h5py.File(out) as f:
        assert f.attrs["step"] == "sensors" and f.attrs["k"] == 3  # root_attrs
        assert f.attrs["n_rejected"] == r.result.n_rejected
        assert "valvectl_version" in f.attrs
        ds = []
        f["sensors"].visititems(lambda _n, o: ds.append(o) if isinstance(o, h5py.Dataset) else None)
        assert len(ds) >= 11 and all("units" in d.attrs for d in ds)  # log/ tables too
    assert r.summary()["n_segments"] == 3


def test_ingest_refuses_before_reading(tmp_path):
    from valvectl.app.sensors import ingest

    with pytest.raises(ConfigError, match="given twice"):
        ingest([LOGS / "rigid.log", LOGS / "rigid.log"], rig=LOGS / "rig.toml")
    with pytest.raises(ConfigError, match="no log"):
        ingest([], rig=LOGS / "rig.toml")
    with pytest.raises(ConfigError):
        ingest([LOGS / "rigid.log"], rig=tmp_path / "missing.toml")


# -------------------------------------------------------------------------- fit-c
@pytest.mark.parametrize(
    "kw, option",
    [
        ({"seide_form": "bogus"}, "--seide-form"),
        ({"window_s": 0.0}, "--window-s"),
        ({"jump_log": float("nan")}, "--jump-log"),
        ({"p_floor": -1.0}, "--p-floor"),
        ({"q_floor": float("inf")}, "--q-floor"),
        ({"n_blocks": 2}, "--n-blocks"),
        ({"area_mm2": 0.0}, "--area-mm2"),
    ],
)
def test_fit_c_validates_options_before_reading(tmp_path, kw, option):
    from valvectl.app.sensors import fit_c

    # the sensors file does not exist: an option error must come first
    with pytest.raises(ConfigError, match=option):
        fit_c(tmp_path / "none.h5", cone=CONE, **kw)


def test_fit_c_round_trip_and_rescaling(spikes_h5, tmp_path):
    """p_bar = p / p_s and Q_bar = Q sqrt(rho/p_s)/(sqrt(2) C S) with each sample's
    branch C S (written out by hand); the writer/reader keep every array."""
    from valvectl.app.sensors import fit_c
    from valvectl.config import load_cone
    from valvectl.fit.seide import seide_from_cone
    from valvectl.io.sensors_h5 import read_pq, write_pq

    r = fit_c(spikes_h5[0], cone=CONE, seide_form="annulus")
    f = r.fit
    p_s = seide_from_cone(load_cone(CONE), "annulus")
    assert f.p_s == p_s and r.seide_form == "annulus"
    lab, names = f.branches.label, f.branches.names
    for name, fb in f.fits.items():
        m = lab == names.index(name)
        np.testing.assert_array_equal(f.CS_mm2[m], fb.CS_mm2)
        np.testing.assert_allclose(f.p_bar[m], f.p[m] / p_s, rtol=1e-15)
        q = f.Q[m] * 1e-6 * math.sqrt(1000.0 / p_s) / (math.sqrt(2) * fb.CS_mm2 * 1e-6)
        np.testing.assert_allclose(f.Q_bar[m], q, rtol=1e-13)
    assert np.isnan(f.CS_mm2[lab < 0]).all()
    out = tmp_path / "fit.h5"
    write_pq(
        out, f, r.provenance(), p_s_form=r.seide_form, results=r.results, root_attrs={"step": "fit"}
    )
    back = read_pq(out)
    np.testing.assert_array_equal(back.p_bar, f.p_bar)
    np.testing.assert_array_equal(back.branch, lab)
    assert back.branch_names == names and list(back.fits["branch"]) == list(f.fits)
    assert back.results["p_s"] == p_s and back.results["p_s_form"] == "annulus"
    with h5py.File(out) as h:
        assert h.attrs["step"] == "fit"


def test_fit_c_rigid_cone_has_no_seide_scale(spikes_h5):
    from valvectl.app.sensors import fit_c

    r = fit_c(spikes_h5[0], cone=CONE_RIGID)
    assert r.fit.p_s is None and r.fit.p_bar is None and r.p_s_variants is None
    assert r.results["p_s"] is None


def test_readers_name_a_foreign_file(tmp_path):
    from valvectl.io.sensors_h5 import read_measured_spikes, read_pq, read_sensors

    bad = tmp_path / "x.h5"
    with h5py.File(bad, "w") as f:
        f["sensors/t"] = np.arange(5.0)
    for read, what in (
        (read_sensors, "/sensors/p"),
        (read_pq, "/pq/t"),
        (read_measured_spikes, "/measured/runs"),
    ):
        with pytest.raises(DataError, match=what):
            read(bad)


# -------------------------------------------------------------------------- noise
def test_noise_window_parsing_and_validation(spikes_h5, tmp_path):
    from valvectl.app.sensors import noise, parse_window

    assert parse_window("-1:2.5") == (-1.0, 2.5)
    for bad in ("5", "2:1", "a:b", "1:inf", "1:2:3"):
        with pytest.raises(ConfigError, match="--window"):
            parse_window(bad)
    with pytest.raises(ConfigError, match="--window"):
        noise(tmp_path / "none.h5", window=(2.0, 1.0))
    r = noise(spikes_h5[0], window=(5.0, 20.0), cone=CONE)
    assert r.dimensionless and r.stats["n"] > 100
    assert r.stats["U0"] == pytest.approx(
        r.stats["Q_mean"] * 1e-6 / (math.pi * 0.0127**2) / (r.stats["omega"] * 0.027), rel=1e-12
    )


# ------------------------------------------------------------------ measured spikes
def test_measured_spikes_round_trip(spikes_h5, tmp_path):
    from valvectl.app.sensors import measured_spikes
    from valvectl.io.sensors_h5 import read_measured_spikes, write_measured_spikes
    from valvectl.provenance import Provenance

    m = measured_spikes(spikes_h5[0], cone=CONE)
    out = tmp_path / "m.h5"
    write_measured_spikes(
        out,
        m.runs,
        m.spikes,
        m.attrs(0.29),
        Provenance.build({}, [spikes_h5[0]]),
        root_attrs={"step": "spikes"},
    )
    runs, spikes, attrs = read_measured_spikes(out)
    np.testing.assert_array_equal(runs["U0"], m.runs["U0"])
    np.testing.assert_array_equal(spikes["delta"], m.spikes["delta"])
    assert attrs["U0_star"] == 0.29 and attrs["omega_per_s"] == m.omega_per_s
    with pytest.raises(ConfigError, match="collapse_drop"):
        measured_spikes(spikes_h5[0], cone=CONE, collapse_drop=1.5)


# -------------------------------------------------------------------------- Seide
def test_one_seide_formula_for_fit_c_and_params():
    """fit.seide is the only implementation: sim.params.from_cone (``params``) gives the
    same p_s as fit-c for every form; the values against the formula written out."""
    from valvectl.config import load_cone
    from valvectl.fit.seide import SEIDE_FORMS, SeideForm, canonical_seide_form, seide_from_cone
    from valvectl.sim.params import from_cone

    c = load_cone(CONE)
    g, m = c.geometry, c.material
    E, e, nu, al = m.E_Pa, g.thickness_mm * 1e-3, m.nu, math.radians(g.alpha_deg)
    annulus = math.pi * ((g.r_b_mm * 1e-3) ** 2 - (g.r_o_mm * 1e-3) ** 2)
    fs = 4 * math.pi * math.sqrt(E * e * E * e**3 / (12 * (1 - nu**2))) * math.cos(al) ** 2
    fs0 = 4 * math.pi * math.sqrt(E * e * E * e**3 / 12) * math.cos(al) ** 2
    hand = {
        "as_written": fs / (annulus / math.pi),
        "annulus": fs / annulus,
        "annulus_nu0": fs0 / annulus,
    }
    for form in SEIDE_FORMS:
        assert seide_from_cone(c, form) == pytest.approx(hand[form], rel=1e-12)
        assert from_cone(c, seide_form=form).p_s_Pa == seide_from_cone(c, form)
        assert from_cone(c, seide_area=form).p_s_Pa == seide_from_cone(c, form)  # old name
    assert from_cone(c, seide_form="annulus_nu0").f_s_N == pytest.approx(fs0, rel=1e-12)
    assert canonical_seide_form(SeideForm.written) == "as_written"
    assert {f.value for f in SeideForm} == {*SEIDE_FORMS, "written"}
    with pytest.raises(ValueError, match="Seide form"):
        canonical_seide_form("area")


# ------------------------------------------------------------------------- layers
def test_sensor_users_do_not_import_the_cli():
    code = (
        "import sys\n"
        "import valvectl.app.sensors, valvectl.io.sensors_h5, valvectl.bench.ingest\n"
        "import valvectl.figures.steps.sensors\n"
        "from valvectl.app.sensors import default_rig; default_rig()\n"
        "bad = [m for m in sys.modules if m.startswith('valvectl.cli')]\n"
        "assert not bad, bad\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
