"""Key space and wire codec of the bus: pure functions, no zenoh."""

import ast
import math
from pathlib import Path

import numpy as np
import pytest

from millsim.errors import SetpointError
from services.bus import codec, keys

BUS_DIR = Path(__file__).resolve().parents[2] / "services" / "bus"


def test_builders_follow_the_key_space():
    assert keys.looper_telemetry(4) == "millsim/hsm/looper/4/telemetry"
    assert keys.stand_telemetry(2, mill="m2") == "millsim/m2/stand/2/telemetry"
    assert keys.events() == "millsim/hsm/events"
    assert keys.looper_setpoint(3) == "millsim/hsm/looper/3/setpoint"
    assert keys.setpoint_wildcard() == "millsim/hsm/looper/*/setpoint"
    assert keys.state() == "millsim/hsm/state"
    assert keys.alive() == "millsim/hsm/alive"
    assert keys.everything("m2") == "millsim/m2/**"


@pytest.mark.parametrize("mill", ["", "a/b", "a*", "h$m", "a b", "x?y"])
def test_builders_refuse_mill_names_that_are_not_one_chunk(mill):
    with pytest.raises(ValueError, match="mill name"):
        keys.looper_telemetry(1, mill=mill)


@pytest.mark.parametrize("n", [-1, True, 1.0, "3"])
def test_builders_refuse_bad_unit_numbers(n):
    with pytest.raises(ValueError, match="looper number"):
        keys.looper_setpoint(n)


def test_setpoint_parser_inverts_the_builder():
    assert keys.parse_setpoint_key(keys.looper_setpoint(5)) == 5
    assert keys.parse_setpoint_key(keys.looper_setpoint(0, mill="m2"), mill="m2") == 0


@pytest.mark.parametrize(
    "key",
    [
        "millsim/hsm/looper/4/telemetry",
        "millsim/hsm/stand/4/setpoint",
        "/millsim/hsm/looper/4/setpoint",
        "millsim/hsm/looper/04/setpoint",
        "millsim/hsm/looper/1234567/setpoint",  # no mill has a million loopers; int() of 10^5 digits is slow
        "millsim/hsm/looper/" + "9" * 100_000 + "/setpoint",
        "millsim/hsm/looper/x/setpoint",
        "millsim/hsm/looper/-1/setpoint",
        "other/hsm/looper/1/setpoint",
        "millsim/hsm/looper/1/setpoint/extra",
    ],
)
def test_setpoint_parser_rejects_other_keys(key):
    assert keys.parse_setpoint_key(key) is None


def test_setpoint_parser_filters_by_mill():
    assert keys.parse_setpoint_key("millsim/m2/looper/1/setpoint", mill="hsm") is None


def test_telemetry_parser_names_unit_and_number():
    parsed = keys.parse_telemetry_key(keys.stand_telemetry(6))
    assert parsed == keys.TelemetryKey(mill="hsm", unit="stand", number=6)
    assert keys.parse_telemetry_key(keys.events()) is None


def test_keys_and_codec_do_not_import_zenoh():
    for name in ("keys.py", "codec.py"):
        tree = ast.parse((BUS_DIR / name).read_text())
        imported = {
            alias.name.split(".")[0] for node in ast.walk(tree) if isinstance(node, ast.Import) for alias in node.names
        }
        imported |= {
            node.module.split(".")[0] for node in ast.walk(tree) if isinstance(node, ast.ImportFrom) and node.module
        }
        assert "zenoh" not in imported and "mcap" not in imported, name


def test_encode_is_compact_and_round_trips():
    sample = {"t": 0.001, "u0": [1.5, -2.0], "controller": "hinf", "seq": 7}
    data = codec.encode(sample)
    assert b" " not in data
    assert codec.decode(data) == sample


def test_encode_accepts_numpy_values():
    data = codec.encode({"theta_deg": np.float64(20.5), "seq": np.int64(3), "u0": np.array([1.0, 2.0])})
    assert codec.decode(data) == {"theta_deg": 20.5, "seq": 3, "u0": [1.0, 2.0]}


@pytest.mark.parametrize(
    "payload, field",
    [
        ({"t": 0.0, "sigma_mpa": math.nan}, "'sigma_mpa'"),
        ({"u1": [0.0, math.inf]}, "'u1[1]'"),
        ({"nested": {"x": np.float64(-np.inf)}}, "'nested.x'"),
        ({"u0": np.array([0.0, np.nan])}, "'u0[1]'"),
    ],
)
def test_encode_refuses_non_finite_and_names_the_field(payload, field):
    with pytest.raises(ValueError, match=field.replace("[", r"\[").replace("]", r"\]")):
        codec.encode(payload)


def test_encode_refuses_unserialisable_values():
    with pytest.raises(ValueError, match="cannot encode"):
        codec.encode({"x": object()})


@pytest.mark.parametrize(
    "payload, reason",
    [
        (b"{not json", "not JSON"),
        (b"[1, 2]", "JSON list"),
        (b'"text"', "JSON str"),
        (b'{"x": NaN}', "NaN"),
        (b"\xff\xfe", "not UTF-8"),
    ],
)
def test_decode_refuses_with_one_line(payload, reason):
    with pytest.raises(ValueError, match=reason) as err:
        codec.decode(payload)
    assert "\n" not in str(err.value)


def test_decode_setpoint_accepts_either_field():
    assert codec.decode_setpoint(b'{"theta_deg": 21}') == {"theta_deg": 21.0}
    assert codec.decode_setpoint(b'{"theta_deg": 21.5, "sigma_mpa": 6}') == {"theta_deg": 21.5, "sigma_mpa": 6.0}


@pytest.mark.parametrize(
    "payload, reason",
    [
        (b"{}", "^give theta_deg, sigma_mpa or both$"),
        (b'{"theta": 1}', "^theta: unknown field$"),
        (b'{"sigma_mpa": "6"}', "^sigma_mpa: Input should be a valid number$"),
        (b'{"sigma_mpa": true}', "^sigma_mpa: Input should be a valid number$"),
        (b'{"theta_deg": 1e999}', "^theta_deg: Input should be a finite number$"),
        (b'{"theta_deg": ' + b"9" * 400 + b"}", r"^payload: theta_deg: a number of 400 characters \(at most 40\)$"),
        (b"[" * 100_000 + b"]" * 100_000, "^payload: nested deeper than 32 levels$"),
        (b'{"theta_deg": 20, "theta_deg": 21}', "^payload: theta_deg: duplicate key$"),
        (b"{not json", "^payload: not valid JSON: "),
    ],
)
def test_decode_setpoint_refuses_bad_shapes(payload, reason):
    """The reader and the model of every door (``millsim.documents``, ``millsim.setpoint``): one line naming
    the field."""
    with pytest.raises(SetpointError, match=reason):
        codec.decode_setpoint(payload)
