"""TLFMParams: defaults from their sources, variants, and validation."""

import math

import pytest

from tlfmctl.params import TABLE1_LINK_INERTIA, TLFMParams


def test_defaults_match_design_notes():
    p = TLFMParams()
    assert p.flexural_rigidity == pytest.approx((2.690, 0.4614), rel=2e-4)
    assert p.hub_inertia == pytest.approx((0.0635, 0.00302), rel=1e-3)
    assert p.joint_limit == pytest.approx((math.pi / 2, math.pi / 2))


def test_table1_bare_link_inertia_is_rho_l3_over_3():
    # Table 1's "inertia of link w.r.t. joints" is the bare beam about its joint to 2-3 %.
    p = TLFMParams()
    for rho, l, table in zip(p.link_density, p.link_length, TABLE1_LINK_INERTIA):
        assert rho * l**3 / 3 == pytest.approx(table, rel=0.035)


def test_variants_are_new_frozen_objects():
    p = TLFMParams()
    q = p.replace(payload_mass=0.3)
    assert (p.payload_mass, q.payload_mass) == (0.157, 0.3)
    assert TLFMParams(payload_mass=0.3) == q
    with pytest.raises(AttributeError):
        p.payload_mass = 1.0


@pytest.mark.parametrize("field, value, words", [
    ("link_length", (0.2, 0.0), "link_length must be positive"),
    ("link_density", (-1.0, 0.3), "link_density must be positive"),
    ("flexural_rigidity", (1.0, float("nan")), "flexural_rigidity must be finite"),
    ("hub_inertia", (-0.1, 0.1), "hub_inertia must be non-negative"),
    ("elbow_mass", -1.0, "elbow_mass must be non-negative"),
    ("payload_mass", float("nan"), "payload_mass must be finite"),
    ("payload_inertia", -1e-6, "payload_inertia must be non-negative"),
    ("modal_damping", -0.01, "modal_damping must be non-negative"),
    ("joint_damping", (0.0, -1.0), "joint_damping must be non-negative"),
    ("link_length", (0.2, 0.2, 0.2), "link_length must be a 2-tuple"),
    ("link_length", 0.2, "link_length must be a 2-tuple"),
    ("payload_mass", "heavy", "payload_mass must be a real number"),
])
def test_bad_values_name_field_and_value(field, value, words):
    with pytest.raises(ValueError, match=words) as info:
        TLFMParams(**{field: value})
    assert repr(value) in str(info.value)


# -- regressions of the 0.1 API probe (issue 8) -------------------------------------------

@pytest.mark.parametrize("changes", [dict(payload_mass=True), dict(link_length=(True, 0.2)),
                                     dict(modal_damping=False)])
def test_booleans_are_not_numbers(changes):
    with pytest.raises(ValueError, match="must .*real numbers?, got"):
        TLFMParams(**changes)


def test_hub_inertia_follows_the_gear_ratio_field():
    """J_h = Kg^2 Jm + Jfix: the reflected rotor inertia scales with the square of the
    instance's own gear ratio, not a module constant."""
    base = TLFMParams()
    half = TLFMParams(gear_ratio=(50.0, 25.0))
    fixture = (7.36e-4, 4.45e-4)
    for i in range(2):
        rotor = base.hub_inertia[i] - fixture[i]
        assert half.hub_inertia[i] - fixture[i] == pytest.approx(rotor / 4, rel=1e-12)
    assert base.replace(gear_ratio=(50.0, 25.0)).hub_inertia == half.hub_inertia
    explicit = TLFMParams(hub_inertia=(0.1, 0.01))
    assert explicit.replace(gear_ratio=(50.0, 25.0)).hub_inertia == (0.1, 0.01)


def test_a_parameters_file_round_trips_every_bit_and_keeps_its_provenance(tmp_path):
    import json

    from tlfmctl import rig
    from tlfmctl.params import read_params_file

    p = rig.identified_params().replace(payload_mass=0.1 + 0.2)   # 0.30000000000000004
    path = p.to_file(tmp_path / "arm.json", provenance={"command": "by hand", "runs": []})
    back, provenance = read_params_file(path)
    assert back == p and back.payload_mass == 0.1 + 0.2 and back.hub_inertia == p.hub_inertia
    assert provenance == {"command": "by hand", "runs": []}
    document = json.loads(path.read_text())
    assert document["units"]["flexural_rigidity"] == "N m^2"
    with pytest.raises(FileExistsError, match="overwrite=True"):
        p.to_file(path)                                  # never replaced unasked
    assert TLFMParams.from_file(TLFMParams().to_file(path, overwrite=True)) == TLFMParams()
    with pytest.raises(ValueError, match="provenance must hold JSON values"):
        p.to_file(tmp_path / "b.json", provenance={"when": object()})
    assert not (tmp_path / "b.json").exists()


@pytest.mark.parametrize("text, words", [
    ("not json", "is not JSON"),
    ('{"format": "other/1", "params": {}}', "is not a tlfmctl parameters file"),
    ('[1, 2]', "is not a tlfmctl parameters file"),
    ('{"format": "tlfmctl.TLFMParams/1", "params": {"link_length": [0.2, 0.2]}}',
     "misses"),
])
def test_a_bad_parameters_file_is_named_with_what_is_wrong(tmp_path, text, words):
    path = tmp_path / "arm.json"
    path.write_text(text)
    with pytest.raises(ValueError, match=words) as error:
        TLFMParams.from_file(path)
    assert "arm.json" in str(error.value)


def test_a_parameters_file_with_an_unknown_or_bad_value_says_which(tmp_path):
    import json

    path = TLFMParams().to_file(tmp_path / "arm.json")
    document = json.loads(path.read_text())
    document["params"]["payload_mas"] = 0.2
    path.write_text(json.dumps(document))
    with pytest.raises(ValueError, match=r"unknown names \['payload_mas'\]"):
        TLFMParams.from_file(path)
    del document["params"]["payload_mas"]
    document["params"]["modal_damping"] = -0.1
    path.write_text(json.dumps(document))
    with pytest.raises(ValueError, match="modal_damping must be non-negative"):
        TLFMParams.from_file(path)
    with pytest.raises(FileNotFoundError, match="no parameters file"):
        TLFMParams.from_file(tmp_path / "none.json")


def test_the_commands_take_an_arm_from_a_file(tmp_path, capsys):
    from tlfmctl.cli import main

    path = TLFMParams(payload_mass=0.345).to_file(tmp_path / "arm.json")
    assert main(["info", "--params", str(path)]) == 0
    out = capsys.readouterr().out
    assert "parameters given" in out and "payload_mass         0.345" in out
    with pytest.raises(SystemExit):
        main(["info", "--params", str(tmp_path / "none.json")])
    assert "--params: no parameters file" in capsys.readouterr().err
