"""Frozen parameter dataclasses: validation, TOML loading, dotted overrides, round trip."""

import dataclasses
import math
import tomllib

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vsbase.errors import ParameterError, VServoError
from vsbase.params import (
    check_multiple,
    check_positive,
    check_range,
    dump_toml,
    from_mapping,
    override,
    parse_assignment,
    to_mapping,
    valid_keys,
)


@dataclasses.dataclass(frozen=True)
class Gains:
    a: float = 150.0
    k3: float = 0.0
    mode: str = "hold"

    def __post_init__(self):
        check_positive("a", self.a)
        if self.k3 < 0:
            raise ParameterError(f"k3 = {self.k3!r} is not allowed: expected >= 0")


@dataclasses.dataclass(frozen=True)
class Cam:
    fps: float = 500.0
    latency_frames: int = 1
    size: tuple[int, int] = (128, 128)
    mirrored: bool = True


@dataclasses.dataclass(frozen=True)
class Cfg:
    duration_s: float = 10.0
    seed: int = 0
    note: str | None = None
    controller: Gains = Gains()
    camera: Cam = Cam()


def test_hierarchy():
    assert issubclass(ParameterError, ValueError) and issubclass(ParameterError, VServoError)


@pytest.mark.parametrize("value", [0.0, -1.0, math.nan, math.inf, "3", True])
def test_check_positive_names_field_and_value(value):
    with pytest.raises(ParameterError, match=r"gain_k1 = .* is not allowed"):
        check_positive("gain_k1", value)


def test_check_range_and_multiple():
    assert check_range("x", 0.5, 0, 1) == 0.5
    with pytest.raises(ParameterError, match=r"\(0, 1\]"):
        check_range("x", 0.0, 0, 1, lo_open=True)
    assert check_multiple("control_dt_s", 1e-3, 1e-4) == 10
    with pytest.raises(ParameterError, match="integer multiple of physics_dt_s"):
        check_multiple("control_dt_s", 1.5e-4, 1e-4)


def test_override_parses_to_field_type_and_validates():
    cfg = override(Cfg(), {"controller.k3": "0.5", "camera.fps": "100", "camera.latency_frames": "2",
                           "camera.size": "64,48", "camera.mirrored": "false", "note": "hello"})
    assert cfg.controller.k3 == 0.5 and cfg.camera.fps == 100.0 and cfg.camera.latency_frames == 2
    assert cfg.camera.size == (64, 48) and cfg.camera.mirrored is False and cfg.note == "hello"
    assert cfg.controller.a == 150.0  # untouched keys keep their values
    with pytest.raises(ParameterError, match=r"controller\.a = -1.0 is not allowed"):
        override(Cfg(), {"controller.a": "-1"})
    with pytest.raises(ParameterError, match=r"camera\.latency_frames = '1.5' .* integer"):
        override(Cfg(), {"camera.latency_frames": "1.5"})


def test_unknown_key_suggests_closest():
    with pytest.raises(ParameterError, match=r"unknown key 'controler.k3'; did you mean 'controller.k3'"):
        override(Cfg(), {"controler.k3": "0"})
    with pytest.raises(ParameterError, match=r"unknown key 'camera.fsp'; did you mean 'camera.fps'"):
        from_mapping(Cfg, {"camera": {"fsp": 3}})


def test_parse_assignment():
    assert parse_assignment("controller.k3 = 0") == ("controller.k3", "0")
    with pytest.raises(ParameterError, match="KEY=VALUE"):
        parse_assignment("controller.k3")


def test_valid_keys():
    assert "controller.k3" in valid_keys(Cfg) and "camera.size" in valid_keys(Cfg)


@settings(max_examples=60, deadline=None)
@given(duration=st.floats(0.01, 1e3), seed=st.integers(0, 2**31), a=st.floats(1e-3, 1e4),
       fps=st.floats(1.0, 1e4), lat=st.integers(0, 10), mirrored=st.booleans())
def test_toml_round_trip(duration, seed, a, fps, lat, mirrored):
    cfg = Cfg(duration_s=duration, seed=seed, controller=Gains(a=a),
              camera=Cam(fps=fps, latency_frames=lat, mirrored=mirrored))
    text = dump_toml(to_mapping(cfg), header="resolved")
    back = from_mapping(Cfg, tomllib.loads(text))
    assert back == cfg  # floats are written with repr(): exact round trip


def test_toml_strings_with_control_characters_round_trip():
    # found by the configuration fuzzer: a source path with \x1f made config.toml unreadable
    for text in ["a\x1fb", 'q"\\x\n\ty\r', "é\x7f", ""]:
        assert tomllib.loads(dump_toml({"s": text}))["s"] == text


def test_nested_messages_name_every_field_by_its_dotted_key():
    @dataclasses.dataclass(frozen=True)
    class Area:
        lo: float = 1.0
        hi: float = 2.0

        def __post_init__(self):
            if self.hi < self.lo:
                raise ParameterError(f"hi = {self.hi!r} is not allowed: expected >= lo = {self.lo!r}")

    @dataclasses.dataclass(frozen=True)
    class Outer:
        area: Area = Area()

    with pytest.raises(ParameterError, match=r"^area\.hi = 0\.5 is not allowed: expected >= area\.lo = 1\.0$"):
        override(Outer(), {"area.hi": "0.5"})


def test_dotted_renaming_leaves_english_words_alone():
    # the gain ``a`` must not turn "expected a finite number" into "expected controller.a finite number"
    with pytest.raises(ParameterError) as e:
        override(Cfg(), {"controller.a": "inf"})
    assert str(e.value) == "controller.a = inf is not allowed: expected a finite number"
    with pytest.raises(ParameterError, match=r"^quadrature = True is not allowed"):
        from vsbase.params import check_choice
        check_choice("quadrature", True, (1, 2, 4))  # a bool is not the integer 1


def test_planar_camera_refuses_points_of_the_wrong_length():
    from vsbase.planar import PlanarCamera
    with pytest.raises(ParameterError, match=r"O_W_m = \(1, 2, 3\) is not allowed: expected 2 numbers"):
        PlanarCamera(1000.0, O_W_m=(1, 2, 3))
    with pytest.raises(ParameterError, match=r"handedness = True"):
        PlanarCamera(1000.0, handedness=True)


# ---------------------------------------------------------------- messages a user reads


def test_suggestions_ignore_case():
    from experiments.visual import SquareConfig
    with pytest.raises(ParameterError, match=r"unknown key 'Camera.FSP'; did you mean 'camera.fps'"):
        override(SquareConfig(), {"Camera.FSP": "250"})


def test_unknown_table_suggests_a_table_not_a_key():
    from experiments.visual import SquareConfig
    with pytest.raises(ParameterError, match=r"unknown table \[cameras\]; did you mean \[camera\]\?") as e:
        from_mapping(SquareConfig, {"cameras": {"fps": 250}})
    assert "camera.fps" not in str(e.value).split("(")[0]


def test_grid_syntax_errors_name_grid():
    from vservo.sweep import parse_grid
    with pytest.raises(ParameterError, match=r"--grid 'camera.fps' is not allowed: expected KEY=V1,V2,\.\.\., "
                                             r"e\.g\. camera\.fps=250,500"):
        parse_grid(["camera.fps"])
