"""Model export: exact JSON round trip, .mat for MATLAB's ss, .npz, atomic writes."""

import json
from datetime import datetime

import numpy as np
import pytest
import scipy.io
from synthetic import ShipLikeSystem

from lim.core.base.errors import BadInput, LimError, Source
from lim.core.base.version import __version__
from lim.core.ident import export
from lim.core.ident.model import LimModel, discrete_form


def model(**changes):
    ac, bc, c = ShipLikeSystem().continuous()
    a, b = discrete_form(ac, bc, 1.0)
    rng = np.random.default_rng(3)
    b = np.hstack([b, b * rng.normal()])  # two inputs, awkward floats
    kw = dict(A=a, B=b, C=c, D=np.zeros((3, 2)), ts_s=1.0, input_names=("dn", "ddelta"),
              input_units=("-", "deg"), output_names=("dx", "dy", "dpsi"),
              output_units=("m", "m", "deg"),
              operating_point={"n": 7.0, "delta_deg": 0.0, "u_mps": 1.1},
              provenance={"campaign": "table1", "plant": {"name": "lng", "hash": "abc123"},
                          "trial_ids": {"dn": [1, 2, 5], "ddelta": [7, 9]}})
    kw.update(changes)
    return LimModel(**kw)


def test_json_round_trip_is_bit_for_bit(tmp_path):
    m = model()
    path = export.export(m, tmp_path / "lim-model.json")
    back = export.load_json(path)
    for k in ("A", "B", "C", "D"):
        assert np.array_equal(getattr(back, k), getattr(m, k))
    assert back.ts_s == m.ts_s and back.input_names == m.input_names
    assert back.output_units == ("m", "m", "deg") and back.operating_point == m.operating_point
    assert back.provenance == m.provenance
    d = json.loads(path.read_text())
    assert d["provenance"]["software"] == f"lim {__version__}"
    assert d["provenance"]["plant"]["hash"] == "abc123"
    ac, bc = np.array(d["continuous"]["A"]), np.array(d["continuous"]["B"])
    a, b = discrete_form(ac, bc, d["ts_s"])
    np.testing.assert_allclose(a, m.A, atol=1e-12)
    np.testing.assert_allclose(b, m.B, atol=1e-12)


def test_mat_holds_what_matlab_ss_needs(tmp_path):
    m = model()
    path = export.export(m, tmp_path / "lim-model.mat")
    mat = scipy.io.loadmat(path)
    for k in ("A", "B", "C", "D"):
        np.testing.assert_array_equal(mat[k], getattr(m, k))
    assert mat["Ts"].item() == 1.0
    assert mat["Ac"].shape == m.A.shape and mat["Bc"].shape == m.B.shape
    assert [x.item() for x in mat["InputName"].ravel()] == ["dn", "ddelta"]
    assert [x.item() for x in mat["OutputUnit"].ravel()] == ["m", "m", "deg"]
    assert json.loads(mat["Provenance"].item())["campaign"] == "table1"


def test_npz_round_trip(tmp_path):
    m = model()
    back = export.load_npz(export.export(m, tmp_path / "m.npz", "npz"))
    assert np.array_equal(back.A, m.A) and back.provenance == m.provenance
    with np.load(tmp_path / "m.npz") as z:
        assert np.array_equal(z["B"], m.B)


def test_model_without_continuous_form_still_exports_and_says_why(tmp_path):
    m = model(A=np.diag([0.9, -0.5, 1.0, 0.8, 0.7]))
    d = json.loads(export.export(m, tmp_path / "m.json").read_text())
    assert d["continuous"] is None and "negative real axis" in d["continuous_error"]
    mat = scipy.io.loadmat(export.export(m, tmp_path / "m.mat"))
    assert "Ac" not in mat and "negative real axis" in mat["ContinuousError"].item()


def test_failed_export_leaves_no_file_and_keeps_the_old_one(tmp_path):
    target = tmp_path / "lim-model.json"
    export.export(model(), target)
    before = target.read_bytes()
    bad = model()
    bad.A[0, 0] = np.nan
    with pytest.raises(LimError, match="NaN"):
        export.export(bad, target, overwrite=True)
    with pytest.raises(LimError, match="NaN"):
        export.export(bad, tmp_path / "new.mat")
    assert target.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["lim-model.json"]


def test_an_existing_file_is_replaced_only_when_asked(tmp_path):
    target = tmp_path / "analyst.json"
    target.write_text("the analyst's own export")
    with pytest.raises(BadInput, match="exists") as exc:
        export.export(model(), target)
    assert (exc.value.param, exc.value.hint.param) == ("path", "overwrite")  # -o, --force
    assert target.read_text() == "the analyst's own export"
    export.export(model(), target, overwrite=True)
    assert export.load_json(target).order == model().order


def test_new_files_follow_the_umask(tmp_path):
    import os

    old = os.umask(0o077)
    try:
        path = export.export(model(), tmp_path / "private.json")
    finally:
        os.umask(old)
    assert path.stat().st_mode & 0o777 == 0o600
    old = os.umask(0o022)
    try:
        path = export.export(model(), tmp_path / "shared.npz")
    finally:
        os.umask(old)
    assert path.stat().st_mode & 0o777 == 0o644


def test_bad_requests(tmp_path):
    with pytest.raises(BadInput, match="names a .json file but the format is mat"):
        export.export(model(), tmp_path / "x.json", "mat")
    assert not (tmp_path / "x.json").exists()
    with pytest.raises(BadInput, match="unknown format 'csv'"):
        export.export(model(), tmp_path / "m.csv")
    with pytest.raises(BadInput, match="does not exist"):
        export.export(model(), tmp_path / "missing" / "m.json")
    (tmp_path / "x.json").write_text('{"format": "something else"}')
    with pytest.raises(BadInput, match="not a lim model"):
        export.load_json(tmp_path / "x.json")
    newer = export.model_to_dict(model()) | {"format_version": 99}
    (tmp_path / "y.json").write_text(json.dumps(newer))
    with pytest.raises(BadInput, match="newer"):
        export.load_json(tmp_path / "y.json")
    (tmp_path / "z.json").write_text("{\n  broken")
    with pytest.raises(BadInput, match="not valid JSON") as exc:
        export.load_json(tmp_path / "z.json")
    assert exc.value.source == Source(str(tmp_path / "z.json"), 2, 3)


def test_an_unstable_model_is_stored_but_only_exported_when_asked_and_then_marked(tmp_path,
                                                                                 capsys):
    import json

    from lim.core.cli.main import main
    from lim.core.ident.export import model_to_dict
    from lim.data import Store

    grows = LimModel(A=np.array([[1.004, 0.1], [0.0, 0.9]]), B=np.array([[0.0], [1.0]]),
                     C=np.array([[1.0, 0.0]]), D=np.zeros((1, 1)), ts_s=1.0,
                     input_names=("du",), output_names=("y",))
    db = tmp_path / "m.db"
    with Store.open(db) as store:
        mid = store.models.save("mimo", None, 2, 1.0, model_to_dict(grows))
    out = tmp_path / "grows.json"
    code = main(["export", str(mid), "-o", str(out), "--db", str(db)])
    err = capsys.readouterr().err
    assert code == 1 and "unstable pole" in err and "1.004" in err and not out.exists()
    assert main(["export", str(mid), "-o", str(out), "--allow-unstable", "--db", str(db)]) == 0
    doc = json.loads(out.read_text())
    assert doc["checks"]["poles"]["stable"] is False and "unstable" in doc["checks"][
        "export_warning"]


def test_every_file_describes_itself_and_round_trips_through_scipy_and_python_control(
        tmp_path):
    import control

    m = model(integrator_states=(0,), channel=None)
    mat_path = export.export(m, tmp_path / "m.mat")
    mat = scipy.io.loadmat(mat_path)
    text = [str(mat[k].item()) for k in ("Format", "Discretisation", "SoftwareVersion")]
    assert text == ["lim-model", "zoh", __version__]
    assert mat["FormatVersion"].item() == export.FORMAT_VERSION == 3
    assert datetime.fromisoformat(str(mat["CreatedAt"].item())).tzinfo is not None
    states = [x.item() for x in mat["StateName"].ravel()]
    assert len(states) == m.order and len(set(states)) == m.order
    sys = control.ss(mat["A"], mat["B"], mat["C"], mat["D"], mat["Ts"].item(),
                     inputs=[x.item() for x in mat["InputName"].ravel()],
                     outputs=[x.item() for x in mat["OutputName"].ravel()], states=states)
    assert sys.input_labels == ["dn", "ddelta"] and sys.output_labels == ["dx", "dy", "dpsi"]
    assert sys.state_labels == export.state_names(m) and sys.dt == m.ts_s
    for k in ("A", "B", "C", "D"):
        assert np.array_equal(getattr(sys, k), getattr(m, k))
    back = export.load_mat(mat_path)  # the whole model, bit for bit
    assert all(np.array_equal(getattr(back, k), getattr(m, k)) for k in ("A", "B", "C", "D"))
    assert back.provenance == m.provenance and back.integrator_states == (0,)
    for suffix in ("json", "npz"):
        path = export.export(m, tmp_path / f"m.{suffix}")
        doc = (json.loads(path.read_text()) if suffix == "json"
               else json.loads(str(np.load(path)["meta"])))
        assert doc["discretisation"] == "zoh" and doc["state_names"] == states
        assert doc["exported"]["format_version"] == 3
        assert doc["exported"]["software_version"] == __version__
    # two exports of one model differ in their creation time alone
    again = json.loads(export.export(m, tmp_path / "again.json").read_text())
    first = json.loads((tmp_path / "m.json").read_text())
    for d in (again, first):
        d["exported"].pop("created_at")
    assert again == first


def test_a_mat_without_the_model_document_is_refused(tmp_path):
    scipy.io.savemat(tmp_path / "old.mat", {"A": np.eye(2)})
    with pytest.raises(BadInput, match="without the lim model document"):
        export.load_mat(tmp_path / "old.mat")


def test_a_model_stored_without_its_hold_out_rule_reads_as_split_by_id():
    d = export.model_to_dict(model(channel="n"))
    d["identification"] = {"method": "structured", "holdout_ids": [5, 10]}
    d["provenance"]["channels"] = {"n": {"order": 4, "identification": {"holdout_ids": [5]}}}
    back = export.model_from_dict(d)
    assert back.identification["holdout_rule"] == "id-order-v0"
    assert back.provenance["channels"]["n"]["identification"]["holdout_rule"] == "id-order-v0"
    d["identification"]["holdout_rule"] = "content-key-v1"
    assert export.model_from_dict(d).identification["holdout_rule"] == "content-key-v1"
