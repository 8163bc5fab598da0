"""The input schemas: strict pydantic models, and their committed JSON Schemas."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from fosplan.data.schemas import (
    SCHEMA_FILES,
    ObservationDocument,
    PackageFileDocument,
    json_schemas,
    validate_document,
)
from fosplan.errors import FileFormatError

DOCS = Path(__file__).resolve().parents[2] / "docs" / "schemas"
PKG = {"name": "box", "mass_kg": 1.4, "envelope_m": [0.34, 0.28],
       "content_m": [0.3, 0.24, 0.05], "edge_distances_m": 0.09}


def test_committed_schemas_are_the_generated_ones() -> None:
    # regenerate with: python -m fosplan.data.schemas docs/schemas
    generated = json_schemas()
    committed = {p.name for p in DOCS.glob("*.schema.json")}
    assert committed == set(SCHEMA_FILES)
    for name, schema in generated.items():
        assert json.loads((DOCS / name).read_text()) == schema, f"{name} is stale"


@pytest.mark.parametrize(("edit", "message"), [
    ({"mass_kg": "1.4"}, "mass_kg = '1.4': Input should be a valid number"),
    ({"mass_kg": True}, "mass_kg = True: Input should be a valid number"),
    ({"envelope_m": [0.34, True]}, r"envelope_m\[1\] = True"),
    ({"envelope_m": [0.34]}, "envelope_m = .*at least 2 items"),
    ({"edge_distances_m": "wide"}, "edge_distances_m = 'wide'"),
    ({"colour": "red"}, r"unknown key\(s\) \['colour'\]; valid: \['content_m'"),
    ({"testbed": {"bending_rigidity_nm": 0.05, "tightness": "loose", "damping_ratio": 0.3,
                  "seal_quality": 0.9}}, "testbed.tightness = 'loose'"),
    ({"testbed": {"bending_rigidity_nm": 0.05, "tightness": 0.5, "damping_ratio": 0.3,
                  "seal_quality": 0.9, "rigid": 1}}, "testbed.rigid = 1"),
])
def test_no_coercion_and_no_unknown_keys(edit: dict, message: str) -> None:
    with pytest.raises(FileFormatError, match=message):
        validate_document(PackageFileDocument, dict(PKG, **edit), "p.json")


def test_missing_keys_and_non_objects_are_named() -> None:
    doc = {k: v for k, v in PKG.items() if k != "mass_kg"}
    with pytest.raises(FileFormatError, match="p.json: missing key 'mass_kg'"):
        validate_document(PackageFileDocument, doc, "p.json")
    with pytest.raises(FileFormatError, match="top level must be a JSON object, got list"):
        validate_document(PackageFileDocument, [1, 2], "p.json")


def test_ints_are_numbers_and_defaults_apply() -> None:
    doc = validate_document(PackageFileDocument, dict(PKG, mass_kg=1), "p.json")
    assert doc.mass_kg == 1 and doc.grasp_point_m is None and doc.testbed is None


def test_files_fosplan_writes_satisfy_the_json_schemas(tmp_path: Path) -> None:
    jsonschema = pytest.importorskip("jsonschema")
    from fosplan.testbed import VirtualCell, table_one
    from fosplan.testbed.files import INSTANCE_FILE, OBSERVATION_FILE, write_pickup

    schemas = json_schemas()
    cell = VirtualCell()
    write_pickup(tmp_path / "pick", cell.pickup(table_one()["P12"], 3), seed=3)
    for name, schema_name in ((OBSERVATION_FILE, "observation.schema.json"),
                              (INSTANCE_FILE, "testbed-instance.schema.json")):
        doc = json.loads((tmp_path / "pick" / name).read_text())
        jsonschema.validate(doc, schemas[schema_name])
        validate_document(SCHEMA_FILES[schema_name], doc, name)
    jsonschema.validate(PKG, schemas["package-file.schema.json"])
    bad = dict(PKG, mass_kg=900.0, name="a\nb")
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(bad, schemas["package-file.schema.json"])


def test_observation_document_fields() -> None:
    doc = {"format": "fosplan-observation", "version": 2, "package": PKG,
           "mass_estimate_kg": 1.4, "point_cloud": "cloud.ply",
           "point_cloud_sha256": "0" * 64, "point_cloud_frame": "tcp",
           "pickup_id": "a" * 32}
    assert validate_document(ObservationDocument, doc, "o.json").point_cloud == "cloud.ply"
    for key, value, msg in (("point_cloud_sha256", "xyz", "point_cloud_sha256 = 'xyz'"),
                            ("point_cloud_frame", "world", "point_cloud_frame = 'world'"),
                            ("version", True, "version = True"),
                            ("mass_estimate_kg", np.inf, "mass_estimate_kg = inf")):
        with pytest.raises(FileFormatError, match=msg):
            validate_document(ObservationDocument, dict(doc, **{key: value}), "o.json")


def test_the_offending_key_is_carried_as_the_field(tmp_path: Path) -> None:
    from fosplan.testbed.files import read_package_file

    for edit, field in (({"mass_kg": "1.4"}, "mass_kg"), ({"colour": 1}, "colour"),
                        ({"envelope_m": [30.0, 28.0]}, "envelope_m"),
                        ({"content_m": [0.3, 0.24, 5.0]}, "content_m")):
        (tmp_path / "p.json").write_text(json.dumps(dict(PKG, **edit)))
        with pytest.raises(FileFormatError) as info:
            read_package_file(tmp_path / "p.json")
        assert info.value.field == field
