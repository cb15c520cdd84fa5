"""``agv-planner import``: documents on stdout or in a file, warnings on stderr, one-line errors; the shipped import is current."""

from __future__ import annotations

import json
from pathlib import Path

from planner_core import Scenario, import_open_rmf_file, import_ros_maps_file
from service.cli import main

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
CLINIC = SCENARIOS / "open-rmf" / "clinic.building.yaml"


def test_import_writes_a_valid_building_and_warns_on_stderr(tmp_path, capsys):
    out = tmp_path / "clinic.json"
    assert main(["import", "open-rmf", str(CLINIC), "--out", str(out), "--lift-stop", "cabin"]) == 0
    written = Scenario.model_validate_json(out.read_text())
    assert written.building() == Scenario.model_validate(import_open_rmf_file(CLINIC, lift_stop="cabin").document).building()
    err = capsys.readouterr().err
    assert "warning: clinic.building.yaml: level 'L1': not used by the planner: models (404), lanes (91)" in err
    assert f"wrote {out}" in err


def test_import_prints_the_building_without_out(capsys):
    assert main(["import", "open-rmf", str(SCENARIOS / "open-rmf" / "office.building.yaml")]) == 0
    assert Scenario.model_validate(json.loads(capsys.readouterr().out)).floors[0].name == "L1"


def test_import_errors_are_one_line(tmp_path, capsys):
    bad = tmp_path / "bad.building.yaml"
    bad.write_text("levels:\n  L1:\n    vertices: [[0, 0, 0, a], [1, 0, 0, b]]\n")
    assert main(["import", "open-rmf", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [
        "agv-planner: error: bad.building.yaml, level 'L1', measurements: the reference level has no measurements, so no scale (metres per pixel)"
    ]
    assert main(["import", "open-rmf", str(tmp_path / "missing.yaml")]) == 2
    assert "missing.yaml: cannot read the file" in capsys.readouterr().err


def test_the_shipped_clinic_is_the_importer_output():
    shipped = Scenario.model_validate_json((SCENARIOS / "open-rmf" / "clinic.json").read_text())
    fresh = Scenario.model_validate(import_open_rmf_file(CLINIC).document)
    assert shipped.building().model_dump(exclude={"description"}) == fresh.building().model_dump(exclude={"description"})
    assert shipped.mission is not None and shipped.description


def test_the_shipped_ros_building_is_the_importer_output():
    shipped = Scenario.model_validate_json((SCENARIOS / "ros-maps" / "depot-warehouse.json").read_text())
    fresh = Scenario.model_validate(import_ros_maps_file(SCENARIOS / "ros-maps" / "depot-warehouse.manifest.yaml").document)
    assert shipped.building() == fresh.building()
    assert shipped.mission is not None
