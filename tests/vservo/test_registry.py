"""vservo.registry: components found by name, and configuration types chosen by robot.kind / controller.law."""

import dataclasses

import numpy as np
import pytest

from experiments.circle import CircleExperiment
from experiments.config import IBVSConfig
from experiments.visual import SquareExperiment, SquareFiveBarExperiment
from robots import FiveBarParams, ThreeRRRParams
from vsbase.errors import ParameterError
from vsbase.params import dump_toml, to_mapping
from vservo import registry
from vservo.cli import main


@dataclasses.dataclass(frozen=True)
class _HoldCfg:
    torque_Nm: float = 0.0


class _ZeroLaw:
    log_columns = ("u_ref_px", "v_ref_px")

    def __init__(self, cfg, ctx):
        self.control_dt_s, self.n, self.cfg, self.ref = ctx.control_dt_s, ctx.model.n_active, cfg, ctx.reference

    def reset(self):
        pass

    def measure(self, t_s, m):
        pass

    def step(self, t_s, q, qd):
        return np.full(self.n, self.cfg.torque_Nm)

    def log_values(self):
        return (0.0, 0.0)


class _ZeroComponent(registry.ControllerComponent):
    name = "test_constant"
    description = "constant torque (test)"
    inputs = "features"
    config_cls = _HoldCfg

    def build(self, cfg, ctx):
        return _ZeroLaw(cfg, ctx)


def test_defaults_keep_the_experiments_own_types():
    cfg = SquareExperiment().resolve_config(None, [])
    assert type(cfg.model) is ThreeRRRParams and type(cfg.controller) is IBVSConfig
    assert (cfg.robot.kind, cfg.controller.law) == ("three_rrr", "ibvs_pid")
    cfg = SquareFiveBarExperiment().resolve_config(None, [])
    assert type(cfg.model) is FiveBarParams and cfg.robot.kind == "five_bar"


def test_robot_kind_chooses_the_model_table():
    cfg = SquareExperiment().resolve_config(None, ["robot.kind=five_bar", "model.m2_kg=0.1"])
    assert type(cfg.model) is FiveBarParams and cfg.model.m2_kg == 0.1
    assert SquareExperiment().build(cfg).robot == "five_bar"


@pytest.fixture
def constant_law():
    registry.register_controller(_ZeroComponent)
    yield
    registry._CONTROLLERS.items.pop("test_constant")


def test_controller_law_chooses_the_controller_table(tmp_path, constant_law):
    exp = SquareExperiment()
    cfg = exp.resolve_config(None, ["controller.law=test_constant", "controller.torque_Nm=0.01"])
    assert cfg.controller.law == "test_constant" and cfg.controller.torque_Nm == 0.01
    setup = exp.build(cfg)
    assert setup.controller_name == "test_constant" and setup.certificate is None
    np.testing.assert_array_equal(setup.controller.step(0.0, None, None), [0.01] * 3)
    # the written config.toml reads back to the same configuration
    path = tmp_path / "config.toml"
    path.write_text(dump_toml(to_mapping(cfg)))
    assert exp.resolve_config(path, []) == cfg
    with pytest.raises(ParameterError, match=r"controller\.k3"):  # an IBVS-PID key, not this law's
        exp.resolve_config(None, ["controller.law=test_constant", "controller.k3=0"])


@pytest.mark.parametrize("sets, message", [
    (["robot.kind=scara"], r"robot\.kind = 'scara' is not allowed: no robot of that name.*three_rrr"),
    (["robot.kind=five_ba"], r"did you mean 'five_bar'"),
    (["controller.law=ctc"], r"controller\.law = 'ctc' is not allowed here: that law reads joints"),
])
def test_unknown_or_unfit_choices_are_refused(sets, message):
    with pytest.raises(ParameterError, match=message):
        SquareExperiment().resolve_config(None, sets)


def test_circle_takes_joint_laws_only():
    cfg = CircleExperiment().resolve_config(None, ["controller.law=pid"])
    assert CircleExperiment().build(cfg).controller_name == "pid"
    with pytest.raises(ParameterError, match="that law reads features"):
        CircleExperiment().resolve_config(None, ["controller.law=ibvs_pid"])


def test_cli_exit_code_for_an_unknown_robot(capsys):
    assert main(["run", "square", "--set", "robot.kind=scara"]) == 2
    assert "robot.kind = 'scara'" in capsys.readouterr().err


def test_list_shows_robots_and_controllers(capsys):
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    assert "robots (robot.kind):" in out and "controllers (controller.law):" in out
    for name in ("three_rrr", "five_bar", "ibvs_pid", "ctc", "pid"):
        assert f"  {name} " in out


def test_a_broken_entry_point_is_listed_with_its_reason(monkeypatch):
    monkeypatch.setattr(registry, "_ROBOTS", registry._Group("vservo.robots", "robot", registry._robot_entry))
    monkeypatch.setattr(registry, "_entry_points", lambda group: [
        ("ghost", "no_such_module:f", lambda: __import__("no_such_module"))])
    assert "robot ghost" in registry.broken()
    with pytest.raises(Exception, match="cannot be used.*ModuleNotFoundError"):
        registry.robot("ghost")
