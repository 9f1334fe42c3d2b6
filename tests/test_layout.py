"""The kernels' layout (app.engine.layout): the record's rows follow the channel list, each row
holds its channel, and scratch rows that live at the same time are distinct."""

import numpy as np
import pytest

from app.engine import layout as L
from app.engine.kernel import new_aux, record_sample
from app.engine.simulate import simulate
from app.scenario.channels import BEARING_CHANNELS, BENCH_CHANNELS


def test_the_record_rows_are_the_channel_list_in_order():
    names = [c.name for c in BEARING_CHANNELS + BENCH_CHANNELS]
    assert list(L.RECORD_ROWS) == names
    assert [L.RECORD_ROWS[n] for n in names] == list(range(len(names)))
    assert (L.N_RECORD, L.N_RECORD_BENCH) == (len(BEARING_CHANNELS), len(BENCH_CHANNELS))
    assert L.ball_rows(L.N_RECORD_BENCH, 9) == (len(names), len(names) + 9)
    assert L.ball_rows(0, 9) == (len(BEARING_CHANNELS), len(BEARING_CHANNELS) + 9)


def test_record_sample_writes_each_channel_into_its_row():
    """Distinct values everywhere: a row that received another channel's value fails."""
    n_b = 3
    y = 1.0 + np.arange(L.N_STATE_BENCH)
    dydt = 100.0 + np.arange(L.N_STATE_BENCH) ** 2
    aux = new_aux()
    aux[:5] = 1000.0 + np.arange(5)
    release, force = 2000.0 + np.arange(n_b), 3000.0 + np.arange(n_b)
    fx, fy, load, omega = -1.0, -2.0, -3.0, -4.0
    release_row, force_row = L.ball_rows(L.N_RECORD_BENCH, n_b)
    columns = np.arange(force_row + n_b, dtype=np.int64)
    record = np.full((2, columns.size), np.nan)
    record_sample(record, 1, columns, y, dydt, fx, fy, load, omega, aux, release, force, L.N_RECORD_BENCH)
    expected = {
        "omega": omega, "load": load, "fx": fx, "fy": fy,
        "acc_x": dydt[L.S_VXS] - dydt[L.S_VXP], "acc_y": dydt[L.S_VYS] - dydt[L.S_VYP],
        "acc_pedestal_x": dydt[L.S_VXP], "acc_pedestal_y": dydt[L.S_VYP], "acc_sensor": dydt[L.S_VYB],
        "xs": y[L.S_XS], "ys": y[L.S_YS], "xp": y[L.S_XP], "yp": y[L.S_YP], "yb": y[L.S_YB],
        "motor_current": y[L.S_CURRENT], "motor_speed": y[L.S_MOTOR_SPEED], "valve_flow": y[L.S_FLOW],
        "cylinder_pressure": y[L.S_PRESSURE], "piston_position": y[L.S_PISTON],
        "piston_velocity": y[L.S_PISTON_SPEED], "motor_voltage": aux[L.AUX_VOLTAGE],
        "valve_current": aux[L.AUX_VALVE_CURRENT], "shaft_torque": aux[L.AUX_TORQUE],
        "speed_command": aux[L.AUX_SPEED_COMMAND], "load_command": aux[L.AUX_LOAD_COMMAND],
    }
    assert set(expected) == set(L.RECORD_ROWS)
    for name, value in expected.items():
        assert record[1, L.RECORD_ROWS[name]] == value, name
    assert list(record[1, release_row:force_row]) == list(release)
    assert list(record[1, force_row:]) == list(force)
    assert np.isnan(record[0]).all()


def test_a_bench_simulation_puts_every_channel_where_its_physics_says():
    """End to end, through the decimator: the commands are the scenario's, the motor turns the
    shaft, the piston compresses the load spring to the load, the sensor rides on the pedestal."""
    balls = [f"ball_release_{j}" for j in range(1, 10)]  # the default bearing's nine
    names = [c.name for c in BEARING_CHANNELS + BENCH_CHANNELS] + ["ball_force_1"] + balls
    result = simulate({"operation": {"mode": "bench", "start": "steady"},
                       "defects": [{"location": "outer"}], "outputs": names,
                       "simulation": {"duration": 0.05, "sample_rate": 20000}})
    c = result.channels
    load, speed = result.scenario["operation"]["load_n"], result.scenario["operation"]["speed_hz"]
    assert abs(load) > 100
    assert c["speed_command"] == pytest.approx(2 * np.pi * speed)
    assert c["load_command"] == pytest.approx(load)
    assert np.mean(c["omega"]) == pytest.approx(2 * np.pi * speed, rel=1e-3)
    assert np.mean(c["motor_speed"]) == pytest.approx(2 * np.pi * speed, rel=1e-3)
    assert np.mean(c["load"]) == pytest.approx(load, rel=1e-3)
    assert np.sign(np.mean(c["fy"])) == np.sign(load)  # the contact carries some of it
    k_env = result.scenario["loading"]["load_spring_stiffness"]
    assert np.mean(c["piston_position"]) * k_env == pytest.approx(load, rel=1e-3)
    assert np.std(c["yb"] - c["yp"]) < np.std(c["yp"])  # the resonator follows the pedestal
    assert np.max(c["ball_force_1"]) > 0 and np.min(c["ball_force_1"]) >= 0
    assert max(np.max(c[b]) for b in balls) > 0  # a ball passes the outer-race defect in 50 ms


def test_scratch_rows_that_live_together_are_distinct():
    exponential = [L.WORK_F, L.WORK_N1, L.WORK_N2, L.WORK_N3, L.WORK_N4, L.WORK_HALF_DECAY,
                   L.WORK_STAGE_A, L.WORK_STAGE_A + 1, L.WORK_STAGE_A + 2, L.WORK_FULL_DECAY]
    rk4_step = [L.WORK_F, L.WORK_K2, L.WORK_K3, L.WORK_K4, L.WORK_STAGE]
    rk4_span = [L.WORK_F, L.WORK_SPAN_K1, L.WORK_K2, L.WORK_K3, L.WORK_K4, L.WORK_SPAN_STAGE]
    for rows in (exponential, rk4_step, rk4_span):
        assert len(set(rows)) == len(rows) and max(rows) < L.N_WORK and min(rows) >= 0
    assert len({L.JUMP_CARRIED, L.JUMP_BEFORE, L.JUMP_AFTER}) == L.N_JUMPS
    assert len({L.AUX_VOLTAGE, L.AUX_VALVE_CURRENT, L.AUX_TORQUE, L.AUX_SPEED_COMMAND, L.AUX_LOAD_COMMAND,
                L.AUX_CAGE, L.AUX_CAGE_COS, L.AUX_CAGE_SIN}) == L.N_AUX


def test_the_operator_blocks_cover_the_bearing_and_the_shaft_once():
    states = L.HORIZONTAL + L.VERTICAL
    assert sorted(states) == list(range(L.N_BEARING))
    assert L.PACKED == len(L.HORIZONTAL) ** 2 + len(L.VERTICAL) ** 2 + len(L.TORSION) ** 2 + 1
    assert set(L.TORSION) == {L.S_MOTOR_SPEED, L.S_TWIST, L.S_SHAFT_SPEED}
