"""``ddmr analyze`` (issue 13): the linearised sampled loop against the hand derivation of
tests/sim/test_sampled_stability.py, against closed forms (computed torque on ideal drives:
L(z) = λT / (z^d (z − 1))), against simulation on a grid of gains and periods, and on the
command line."""

import importlib.util
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from ddmr.analysis import stability as st
from ddmr.cli import main
from ddmr.scenario import build, load_scenario, validate_data

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "src" / "ddmr" / "scenarios" / "paper_payload_pid.toml"
QUIET_KBBC = {"k1": 1e-9, "k2": 1e-9, "k3": 1e-9}      # the outer loop off: the velocity loops alone


def _hand():
    """The hand derivation of the 1 kHz PID's ω loop (its own test file, loaded by path)."""
    spec = importlib.util.spec_from_file_location("hand", ROOT / "tests" / "sim" / "test_sampled_stability.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _spec(**sections):
    doc = {"trajectory": {"kind": "line", "speed_m_s": 1.0}, "simulation": {"mode": "sampled", "duration_s": 1.0}}
    for k, v in sections.items():
        doc[k] = {**doc.get(k, {}), **v}
    return build(validate_data(doc))


@pytest.mark.parametrize("kd", [2.55, 1.0, 0.25])
def test_the_omega_loop_is_the_hand_derivation(kd):
    # the paper's K_p, K_i at 1 kHz with a 5 ms derivative filter, about v = 1 m/s. The hand
    # derivation holds the input exactly (a matrix exponential), the engine steps the plant
    # with RK4: at the scenario's 4 substeps they differ by 6e-5 (RK4's error on the motors'
    # 0.9 ms mode at h = 0.25 ms); at 16 substeps the error is ~2e-7 a period
    spec = _spec(controller={"kinematic": QUIET_KBBC, "pid": {"kp": 95.0, "ki": 65.0, "kd": kd}},
                 simulation={"substeps": 16})
    m = st.linearise(spec, speed_m_s=1.0)
    hand = _hand().omega_loop_spectral_radius(95.0, 65.0, kd, v=1.0)
    inner = st.pieces(spec, m, outer=False)
    assert st.channel_radius(inner, "omega") == pytest.approx(hand, rel=2e-6)
    if hand > 1.0:          # with the (quiet) outer loop too; stable, its pose modes sit at 1 − 1e-13
        assert st.spectral_radius(m, "omega") == pytest.approx(hand, rel=2e-6)


def test_the_papers_gains_with_kbbc_are_unstable_at_1khz_and_the_pieces_are_the_engine():
    spec = build(load_scenario(PAPER, ['simulation.mode="sampled"']))
    m = st.linearise(spec, speed_m_s=1.0)
    assert st.spectral_radius(m) == pytest.approx(1.69, abs=0.02) and st.verdict(st.spectral_radius(m)) == "unstable"
    assert st.spectral_radius(m, "v") < 1.0 < st.spectral_radius(m, "omega")
    # the plant step and the cascade, linearised apart and put back together, are the engine's map
    assert st.pieces(spec, m).assembled_error < 1e-8


@pytest.mark.parametrize("delay", [0, 1, 3])
def test_margins_of_computed_torque_are_the_closed_form(delay):
    # ideal drives, computed torque at λ = 50 1/s: each channel's loop is λT/(z^d (z − 1)):
    # |L| = 1 at 2 sin(ωT/2) = λT, phase −90° − ωT/2 − d ωT; gain margin 2 sin(π/(2(2d+1)))/(λT)
    lam, T = 50.0, 1e-3
    spec = _spec(actuator={"kind": "torque"}, controller={"velocity_loop": "computed_torque", "kinematic": QUIET_KBBC},
                 disturbances={"control_delay_samples": delay} if delay else {})
    m = st.linearise(spec, speed_m_s=1.0)
    inner = st.pieces(spec, m, outer=False)
    L = st.loop_transfer(inner, "v", T)
    wc = 2.0 * math.asin(lam * T / 2.0) / T
    got = st.margins(L)
    assert got["gain_crossover_rad_s"] == pytest.approx(wc, rel=1e-6)
    assert got["phase_margin_deg"] == pytest.approx(90.0 - math.degrees(wc * T / 2) - delay * math.degrees(wc * T),
                                                    abs=1e-5)
    gm = 2.0 * math.sin(math.pi / (2 * (2 * delay + 1))) / (lam * T)
    assert 1.0 / abs(st.frequency_response(L, [got["phase_crossover_rad_s"]])[0]) == pytest.approx(gm, rel=1e-6)
    g = st.gain_range(inner, "v")
    assert g["stable_at_1"] and g["low"] == 0.0 and g["high"] == pytest.approx(gm, rel=1e-6)


def test_the_largest_stable_period_of_computed_torque_is_2_over_lambda():
    # the v loop's pole 1 − λ'T leaves the unit circle at T = 2/λ', λ' = λ + k1 (KBBC's v̇_c
    # feeds −k1 v forward); the ω loop's at 2/λ as well, the outer loop (small gains) later
    k1 = 0.01
    spec = _spec(actuator={"kind": "torque"}, controller={"velocity_loop": "computed_torque",
                                                           "kinematic": {"k1": k1, "k2": 0.01, "k3": 0.01}})
    out = st.largest_stable_period(spec, 1.0)
    assert out["limited_by"] == "stability"
    assert out["largest_stable_period_s"] == pytest.approx(2.0 / (50.0 + k1), rel=2e-3)


def _perturbed_growth(kp, ki, kd, period, n):
    """|δω| after n samples of a 1e-12 rad/s yaw-rate kick on a line, over its start."""
    from ddmr import Backstepping, Line, PIDGains, PIDVelocity, Plant, TrackingController, simulate
    g = PIDGains(kp=kp, ki=ki, kd=kd)
    ctrl = TrackingController(kinematic=Backstepping(), velocity=PIDVelocity(linear=g, angular=g,
                                                                            derivative_filter_s=0.005))
    r = simulate(Plant(), ctrl, Line(speed_m_s=1.0), duration_s=n * period, control_period_s=period, substeps=8,
                 initial_state=[0.0, 0.0, 0.0, 1.0, 1e-12, 0.0, 0.0])
    w = np.abs(r["omega"])
    return float(w[-n // 5:].max() / 1e-12)


@pytest.mark.parametrize("kd, period", [(2.55, 1e-3), (1.0, 1e-3), (0.25, 1e-3), (2.55, 2e-4), (0.25, 2e-3),
                                        (1.0, 5e-4)])
def test_the_verdict_agrees_with_simulation(kd, period):
    spec = _spec(controller={"pid": {"kp": 95.0, "ki": 65.0, "kd": kd}},
                 simulation={"control_period_s": period})
    rho = st.spectral_radius(st.linearise(spec, speed_m_s=1.0))
    assert rho > 1.01 or rho < 1.0 - 1e-6               # the grid avoids the boundary (a stable loop's
    #                                                      slowest poles, its integrators', sit near 1)
    growth = _perturbed_growth(95.0, 65.0, kd, period, 600)
    if rho > 1.0:
        assert growth > 1e3                             # rho^480 > 1e2 at the least here
    else:
        assert growth < 10.0


def test_analyze_from_the_command_line(tmp_path, capsys):
    assert main(["analyze", str(PAPER), "--set", "simulation.mode=\"sampled\"", "--json",
                 "--figures", str(tmp_path / "fig")]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["verdict"] == "unstable" and len(doc["phases"]) == 2          # before and after the payload
    first = doc["phases"][0]
    assert first["velocity_loops"]["omega"]["gain_margin"] < 1.0 < first["velocity_loops"]["v"]["gain_margin"]
    assert first["period"]["limited_by"] == "stability" and first["period"]["largest_stable_period_s"] < 1e-3
    assert (tmp_path / "fig" / "bode.png").exists() and (tmp_path / "fig" / "poles.png").exists()
    # the tuned gains of docs/gains.md are stable at 1 kHz
    assert main(["analyze", str(PAPER), "--set", "simulation.mode=\"sampled\"", "--set", "controller.pid.kp=20",
                 "--set", "controller.pid.kd=0.05", "--no-period-search"]) == 0
    out = capsys.readouterr().out
    assert "(stable)" in out.splitlines()[1]


@pytest.mark.parametrize("sets, message", [
    (["controller.tracking=\"nmpc\""], "controller.tracking: 'nmpc' plans in Python"),
    (["controller.pid.kp=-1"], "controller.pid.kp"),
])
def test_what_it_cannot_analyse_is_one_line(capsys, sets, message):
    args = ["analyze", str(PAPER)] + [a for s in sets for a in ("--set", s)]
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]


def test_a_bad_speed_is_one_line(capsys):
    assert main(["analyze", str(PAPER), "--speed", "-1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--speed: must be a finite speed > 0 [m/s], got -1.0" in err[0]


@pytest.mark.parametrize("loop, message", [
    ("smc", "controller.smc: the loop is not differentiable at its equilibrium, so it has no linearisation to "
            "analyse (a switching law): give it a boundary layer"),
    ("sta", "controller.sta: the loop is not differentiable"),
])
def test_a_switching_law_is_refused(loop, message):
    spec = build(load_scenario(PAPER, ['simulation.mode="sampled"', f'controller.velocity_loop="{loop}"']))
    with pytest.raises(st.AnalysisError, match=re.escape(message)):
        st.analyze(spec, search_period=False)


def test_a_smooth_sliding_mode_and_a_users_robot_are_analysed():
    # SMC with a boundary layer (tanh) is smooth; on a 3 kg robot with 24 V motors
    robot = {"chassis_mass_kg": 3.0, "wheel_radius_m": 0.05, "half_track_m": 0.15, "com_offset_m": 0.02}
    motors = {"armature_resistance_ohm": 4.0, "armature_inductance_h": 0.0015, "torque_constant_nm_a": 0.035,
              "back_emf_constant_v_s_rad": 0.035, "gear_ratio": 19.0, "supply_voltage_v": 24.0}
    spec = _spec(robot=robot, motors=motors, controller={"velocity_loop": "smc", "smc": {
        "alpha_v": 100.0, "alpha_w": 100.0, "boundary_layer_v": 1.0, "boundary_layer_w": 1.0}})
    a = st.analyze(spec, search_period=False)
    ph = a["phases"][0]
    assert a["verdict"] == "stable" and ph["assembled_error"] < 1e-8 and not ph["saturated"]
    assert all(lp["stable"] and lp["gain_margin"] > 1.0 for lp in ph["velocity_loops"].values())


@pytest.mark.parametrize("delay_s", [0.0, 0.04])
def test_a_lagging_drive_has_its_lag_pole_and_its_transport_delay(delay_s):
    # cmd_vel wheels (velocity_lag, no acceleration limit) at 50 Hz with the tracking law quiet:
    # each wheel speed is w[k+1] = a w[k] + (1 − a) w_c[k − d] (the command held over the
    # period), so the loop has the pole a twice (v and ω), and the actuator's transport delay
    # of d = 2 periods puts 2 d poles at 0, a queue of d commands of the two wheels; a delay of
    # 1.5 periods is refused in one line (the linearisation holds one input a period)
    T, tau = 0.02, 0.12
    spec = _spec(actuator={"kind": "velocity_lag", "tau_s": tau, "transport_delay_s": delay_s},
                 controller={"velocity_loop": "none", "kinematic": QUIET_KBBC}, simulation={"control_period_s": T})
    m = st.linearise(spec, speed_m_s=0.2)
    eig = np.linalg.eigvals(m.closed)
    # the engine integrates the lag with RK4: its pole is RK4's polynomial at z = −h/τ to the
    # power of the substeps (within RK4's error, z⁵/120 a step, of exp(−T/τ))
    n = spec.sim_kwargs["substeps"]
    z = -T / n / tau
    rk4 = (1 + z + z * z / 2 + z ** 3 / 6 + z ** 4 / 24) ** n
    assert abs(rk4 - math.exp(-T / tau)) < n * abs(z) ** 5 / 120
    assert np.sum(np.abs(eig - rk4) < 1e-9) == 2, eig
    d = round(delay_s / T)
    assert sum(lab.endswith("samples ago") for lab in m.labels) == 2 * d
    # (a d-fold eigenvalue 0 of the queue's nilpotent block is computed to about the d-th root
    # of the round-off: 1e-3 is that, not looser)
    assert np.sum(np.abs(eig) < 1e-3) == 2 * d, eig
    with pytest.raises(st.AnalysisError, match="whole periods of actuation"):
        st.linearise(_spec(actuator={"kind": "velocity_lag", "tau_s": tau, "transport_delay_s": 0.03},
                           controller={"velocity_loop": "none", "kinematic": QUIET_KBBC},
                           simulation={"control_period_s": T}), speed_m_s=0.2)
