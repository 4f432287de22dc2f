"""Plant inputs that are refused, and the public-API fallback of the pymunk fast paths."""

import numpy as np
import pytest

import robots
import robots.pymunk_common as pc
from robots import chipmunk_loop
from vsbase.errors import ParameterError


@pytest.mark.parametrize("tau,n,match", [
    ([np.nan, 0.0], 1, "finite torques"), ([0.0, 0.0, 0.0], 1, "2 finite torques"),
    ([0.0, 0.0], 0, "n_substeps = 0"), ([0.0, 0.0], -3, "n_substeps = -3"),
    ([0.0, 0.0], 2.5, "n_substeps = 2.5"), ([0.0, 0.0], True, "n_substeps = True"),
])
def test_bad_step_inputs_are_refused_and_leave_the_plant_usable(tau, n, match):
    fb = robots.five_bar()
    plant = fb.plant()
    plant.reset(fb.home())
    q = plant.q
    with pytest.raises(ParameterError, match=match):
        plant.step(tau, n)
    np.testing.assert_array_equal(plant.q, q)  # nothing happened
    assert plant.t_s == 0.0
    plant.step([0.0, 0.0], 2)
    assert plant.t_s == pytest.approx(2e-4)


def test_a_closed_plant_refuses_to_step_until_reset():
    fb = robots.five_bar()
    plant = fb.plant()
    plant.close()
    with pytest.raises(ParameterError, match="closed"):
        plant.step([0.0, 0.0], 1)
    plant.reset(fb.home())
    plant.step([0.0, 0.0], 1)


@pytest.mark.parametrize("name", ["five_bar", "three_rrr"])
@pytest.mark.parametrize("loaded", [False, True])
def test_public_api_fallback_gives_the_same_trajectory(name, loaded, monkeypatch):
    # the compiled loop (robots.chipmunk_loop.advance) calls Chipmunk's C functions; the public-API
    # fallback runs the same operations: they must agree to round-off, friction and disturbance
    # included, over tick counts that change the substep from call to call (1, 3, 4, 7, 10 ticks)
    p = robots.FiveBarParams if name == "five_bar" else robots.ThreeRRRParams
    params = p(viscous_Nms=0.01, coulomb_Nm=0.005) if loaded else p()
    model = getattr(robots, name)(params)
    paths = []

    def run():
        plant = model.plant(disturbance_N=(0.05, -0.03) if loaded else (0.0, 0.0))
        plant.reset(model.home())
        paths.append(plant._compiled)
        out = []
        for k in range(30):
            plant.step(0.02 * np.cos(0.2 * k + np.arange(model.n_active)), (1, 3, 4, 7, 10)[k % 5])
            out.append(np.concatenate([plant.q, plant.qd, plant.p_WE, [plant.loop_gap_m()]]))
        out.append(plant.link_segments().ravel())
        return np.concatenate(out)

    fast = run()
    monkeypatch.setattr(pc, "_FAST", False)
    slow = run()
    assert paths == [chipmunk_loop.AVAILABLE and chipmunk_loop.poses_work(), False]
    assert np.ptp(fast) > 0.1
    np.testing.assert_allclose(slow, fast, rtol=0, atol=1e-12)
