"""mjcf/README.md's parameter table is VehicleParams' own (one source of truth)."""

from pathlib import Path

from halfcar_mj.params import describe


def test_parameter_table_is_generated_from_vehicle_params():
    text = (Path(__file__).resolve().parents[1] / "mjcf" / "README.md").read_text()
    block = text.split("<!-- BEGIN PARAMS", 1)[1].split("-->", 1)[1].split("<!-- END PARAMS -->", 1)[0]
    assert block.strip() == describe().strip()
