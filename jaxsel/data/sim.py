"""Simulated vibration logs of the magnetic-adhesion wall-climbing robot (paper §3.1, §3.2, §4.1).

A run climbs with all six pads adhered. The track bends progressively (angle θ grows, with a
slow random wobble); a pad holds while ‖F_m(θ)‖ ≥ ‖F_g(θ)‖, so the weaker pads let go one by
one and N falls 6 → 5 → 4 (Safe → Potential Hazard → Hazard). The body is a mass–spring–damper
whose stiffness is N·k_i, so ω_nat = sqrt(N·k_i/m) and ζ = c/(2·sqrt(m·N·k_i)) move with N and
with the load. The sensor sits on a carbon-fibre cantilever (base-excitation transmissibility
|H(ω)|), is mounted with a random rotation, sees 1 g of gravity, and adds bias, drift, noise
and quantization (Table 1).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from scipy import optimize, signal
from scipy.spatial.transform import Rotation

LABELS = ("Safe", "Potential Hazard", "Hazard")
GRAVITY = 9.81  # m/s²


@dataclasses.dataclass(frozen=True)
class RobotParams:
    """Every physical constant of the simulator, in SI units unless the name says otherwise."""

    # Experiment grid (§4.1).
    loads_kg: tuple = (1.0, 2.0, 3.0, 5.0)
    wall_angles_deg: tuple = (55.0, 65.0)
    repeats: int = 3
    samples_per_run: int = 50_000
    sample_rate_hz: float = 100.0
    # Robot body and pad contact (§3.1).
    robot_mass_kg: float = 3.0
    pads_total: int = 6
    pad_stiffness_n_per_m: float = 4000.0  # k_i, one adhered pad
    contact_damping_ns_per_m: float = 30.0  # c
    run_stiffness_spread: float = 0.05  # relative std of k_i between runs (assembly, wall finish)
    run_damping_spread: float = 0.15  # relative std of c between runs
    # Adhesion (§3.1): F_m = [k/L_h², F_d cosθ, F_a cosθ], F_g = (G_a+G_b) sin(θ+α).
    magnet_coeff_n_m2: float = 1.0e-4  # k
    magnet_gap_m: float = 1.0e-3  # L_h at θ = 0
    pad_lever_m: float = 1.0e-2  # L_h grows by lever·sinθ as the track bends
    restoring_force_n: tuple = (50.0, 46.0, 44.0, 66.0, 68.0, 70.0)  # F_d per pad (1, 2, 3 weak)
    tension_force_n: float = 30.0  # F_a
    bend_schedule: tuple = (1.3, 1.0)  # θ starts/ends this many pad-1→2 spans before/after them
    bend_wobble: float = 0.1  # std of the slow random wobble of θ, in those spans
    bend_wobble_tau_s: float = 20.0  # correlation time of that wobble
    # Excitation: track/pad engagement, motor harmonics, broadband, lift-off slaps.
    track_speed_m_per_s: float = 0.02
    pad_pitch_m: float = 0.025
    engagement_impulse_n: float = 2.0
    motor_harmonics_hz: tuple = (6.3, 12.6, 18.9)
    motor_force_n: tuple = (0.6, 0.35, 0.2)
    broadband_force_n: float = 0.6  # std of white force noise per sample (sets task difficulty)
    liftoff_slap_n: float = 5.0  # impulse when a non-adhered pad slaps the wall
    # Carbon-fibre rod (§3.2): cantilever k = 3EI/L³, sensor as tip mass.
    rod_length_m: float = 0.40
    rod_diameter_m: float = 0.003
    rod_youngs_modulus_pa: float = 150e9
    rod_damping_ratio: float = 0.08
    sensor_mass_kg: float = 0.012
    # Sensor (Table 1), readings in m/s².
    sensor_bias: tuple = (0.5, 1.0)  # |static zero bias| range per axis
    sensor_drift_std: float = 0.01  # random-walk drift per sqrt(second)
    sensor_noise_rms: float = 0.015
    sensor_resolution: float = 0.061  # per LSB
    vibration_gain: float = 1.0  # body acceleration → sensor units along the wall normal
    lateral_fraction: float = 0.3  # share of vibration seen on the in-plane axes

    def rod_stiffness(self) -> float:
        inertia = math.pi * self.rod_diameter_m**4 / 64.0
        return 3.0 * self.rod_youngs_modulus_pa * inertia / self.rod_length_m**3

    def conditions(self):
        """(load_kg, wall_angle_deg) for every condition, in condition-id order."""
        return [(load, ang) for load in self.loads_kg for ang in self.wall_angles_deg]


def natural_frequency(n_pads, mass_kg, params: RobotParams):
    """ω_nat = sqrt(N·k_i / m) in rad/s."""
    return np.sqrt(n_pads * params.pad_stiffness_n_per_m / mass_kg)


def damping_ratio(n_pads, mass_kg, params: RobotParams):
    """ζ = c / (2·sqrt(m·N·k_i))."""
    return params.contact_damping_ns_per_m / (
        2.0 * np.sqrt(mass_kg * n_pads * params.pad_stiffness_n_per_m)
    )


def contact_system(n_pads, mass_kg, k_i, c):
    """Continuous state space (A, B, C) of m·ẍ + c·ẋ + N·k_i·x = F with the body's
    acceleration as output: its poles are −ζω_nat ± iω_nat·sqrt(1 − ζ²)."""
    k = n_pads * k_i
    a = np.array([[0.0, 1.0], [-k / mass_kg, -c / mass_kg]])
    b = np.array([[0.0], [1.0 / mass_kg]])
    return a, b, np.array([[-k / mass_kg, -c / mass_kg]])


def rod_transmissibility(omega, params: RobotParams):
    """|H(ω)| = sqrt(k² + (ωc)²) / sqrt((k − Mω²)² + (ωc)²) for the sensor on the rod."""
    k, m = params.rod_stiffness(), params.sensor_mass_kg
    c = 2.0 * params.rod_damping_ratio * math.sqrt(k * m)
    omega = np.asarray(omega, dtype=float)
    return np.sqrt(k**2 + (omega * c) ** 2) / np.sqrt((k - m * omega**2) ** 2 + (omega * c) ** 2)


def adhesion_margin(theta, pad, load_kg, wall_angle_deg, params: RobotParams):
    """‖F_m‖ − ‖F_g‖ for one pad at track bending angle θ (rad); the pad holds while ≥ 0."""
    gap = params.magnet_gap_m + params.pad_lever_m * np.sin(theta)
    f_m = np.stack(
        [
            params.magnet_coeff_n_m2 / gap**2 * np.ones_like(theta),
            params.restoring_force_n[pad] * np.cos(theta),
            params.tension_force_n * np.cos(theta),
        ]
    )
    weight = (params.robot_mass_kg + load_kg) * GRAVITY
    f_g = weight * np.abs(np.sin(theta + math.radians(wall_angle_deg)))
    return np.linalg.norm(f_m, axis=0) - f_g


def critical_angle(pad, load_kg, wall_angle_deg, params: RobotParams) -> float:
    """Smallest bending angle at which ``pad`` can no longer adhere (rad)."""
    grid = np.linspace(0.0, math.pi / 2, 2001)
    margin = adhesion_margin(grid, pad, load_kg, wall_angle_deg, params)
    neg = np.flatnonzero(margin < 0)
    if len(neg) == 0:
        return math.pi / 2
    if neg[0] == 0:
        return 0.0
    lo, hi = grid[neg[0] - 1], grid[neg[0]]
    return optimize.brentq(
        lambda t: adhesion_margin(np.array(t), pad, load_kg, wall_angle_deg, params), lo, hi
    )


def _ou_process(rng, n, dt, tau, std):
    """Ornstein–Uhlenbeck noise: slow, stationary wobble with correlation time ``tau``."""
    a = math.exp(-dt / tau)
    w = rng.normal(0.0, std * math.sqrt(1 - a * a), n)
    return signal.lfilter([1.0], [1.0, -a], w)


def adhered_pads(rng, load_kg, wall_angle_deg, params: RobotParams):
    """Per-sample number of adhered pads N(t), non-increasing, from the adhesion condition."""
    n = params.samples_per_run
    dt = 1.0 / params.sample_rate_hz
    crit = sorted(critical_angle(p, load_kg, wall_angle_deg, params) for p in range(6))
    # The operator climbs until two pads have let go (§4.1): θ sweeps linearly across the first
    # two critical angles, so the run holds all three states.
    span = crit[1] - crit[0]
    lead, tail = params.bend_schedule
    ramp = np.linspace(crit[0] - lead * span, crit[1] + tail * span, n)
    wobble = _ou_process(rng, n, dt, params.bend_wobble_tau_s, params.bend_wobble * span)
    theta = np.maximum.accumulate(np.clip(ramp + wobble, 0.0, None))  # a bent track stays bent
    failed = np.zeros(n, dtype=np.int64)
    for pad in range(params.pads_total):
        margin = adhesion_margin(theta, pad, load_kg, wall_angle_deg, params)
        lost = np.maximum.accumulate(margin < 0)  # hysteresis: a lost pad stays lost
        failed += lost
    return params.pads_total - np.minimum(failed, 2)


def _state_trajectory(ad, bd, u, x0):
    """States x[k] of x[k+1] = A x[k] + B u[k] from x[0] = x0, with no Python loop over time."""
    num, den = signal.ss2tf(ad, bd, np.eye(2), np.zeros((2, 1)))
    forced = np.stack([signal.lfilter(num[i], den, u) for i in range(2)], axis=1)
    evals, evecs = np.linalg.eig(ad)
    coeffs = np.linalg.solve(evecs, x0.astype(complex))
    powers = evals[None, :] ** np.arange(len(u))[:, None]
    free = ((powers * coeffs[None, :]) @ evecs.T).real
    return forced + free


def _body_response(rng, n_pads, mass, k_i, c, params: RobotParams):
    """Body acceleration of m·ẍ + c·ẋ + N·k_i·x = F(t), stiffness switching with N(t)."""
    n = len(n_pads)
    fs = params.sample_rate_hz
    t = np.arange(n) / fs
    force = rng.normal(0.0, params.broadband_force_n, n)
    for f_hz, amp in zip(params.motor_harmonics_hz, params.motor_force_n, strict=True):
        jitter = 1.0 + 0.01 * rng.standard_normal()
        force += (
            amp
            * rng.uniform(0.7, 1.3)
            * np.sin(2 * math.pi * f_hz * jitter * t + rng.uniform(0, 2 * math.pi))
        )
    pad_rate = params.track_speed_m_per_s / params.pad_pitch_m
    period = max(1, int(round(fs / pad_rate)))
    phase = int(rng.integers(period))
    force[phase::period] += params.engagement_impulse_n * rng.uniform(
        0.8, 1.2, len(force[phase::period])
    )
    # A pad that cannot adhere slaps the wall each time it rolls into the adhesion zone.
    n_failed = params.pads_total - n_pads
    slaps = np.zeros(n)
    slaps[(phase + period // 2) :: period] = 1.0
    force += slaps * n_failed * params.liftoff_slap_n * rng.uniform(0.5, 1.5, n)

    out = np.empty(n)
    state = np.zeros(2)
    bounds = np.flatnonzero(np.diff(n_pads)) + 1
    for seg_start, seg_end in zip(np.r_[0, bounds], np.r_[bounds, n], strict=True):
        a, b, cmat = contact_system(n_pads[seg_start], mass, k_i, c)
        ad, bd, *_ = signal.cont2discrete((a, b, cmat, np.zeros((1, 1))), 1.0 / fs, method="zoh")
        u = force[seg_start:seg_end]
        x = _state_trajectory(ad, bd, u, state)
        out[seg_start:seg_end] = x @ cmat[0] + u / mass
        state = ad @ x[-1] + bd[:, 0] * u[-1]
    return out


def rod_filter(params: RobotParams):
    """Digital (b, a) of the rod's base-excitation transfer function (c s + k)/(M s² + c s + k),
    by the bilinear transform at the sample rate; its magnitude is ``rod_transmissibility``."""
    k, m = params.rod_stiffness(), params.sensor_mass_kg
    c = 2.0 * params.rod_damping_ratio * math.sqrt(k * m)
    return signal.bilinear([c, k], [m, c, k], fs=params.sample_rate_hz)


def _through_rod(accel, params: RobotParams):
    """Body acceleration as the sensor on the rod feels it."""
    return signal.lfilter(*rod_filter(params), accel)


def _sensor(rng, vib, wall_angle_deg, params: RobotParams):
    """3-axis reading: gravity + vibration in the world frame, rotated by a random mounting."""
    n = len(vib)
    alpha = math.radians(wall_angle_deg)
    normal = np.array([math.sin(alpha), 0.0, math.cos(alpha)])
    lateral_dirs = np.array([[0.0, 1.0, 0.0], [math.cos(alpha), 0.0, -math.sin(alpha)]])
    lat_sig = params.lateral_fraction * vib[:, None] * rng.normal(0.0, 1.0, 2)[None, :]
    world = (
        np.array([0.0, 0.0, -GRAVITY])[None, :]
        + params.vibration_gain * vib[:, None] * normal[None, :]
        + lat_sig @ lateral_dirs
    )
    mount = Rotation.random(random_state=rng).as_matrix()
    reading = world @ mount.T
    lo, hi = params.sensor_bias
    bias = rng.uniform(lo, hi, 3) * rng.choice([-1.0, 1.0], 3)
    drift = np.cumsum(
        rng.normal(0.0, params.sensor_drift_std / math.sqrt(params.sample_rate_hz), (n, 3)), axis=0
    )
    reading = reading + bias + drift + rng.normal(0.0, params.sensor_noise_rms, (n, 3))
    return np.round(reading / params.sensor_resolution) * params.sensor_resolution


def simulate_run(rng, load_kg, wall_angle_deg, params: RobotParams):
    """One run: (signals (n, 3) float32, labels (n,) int8) for a load and a wall angle."""
    n_pads = adhered_pads(rng, load_kg, wall_angle_deg, params)
    mass = params.robot_mass_kg + load_kg
    k_i = params.pad_stiffness_n_per_m * (1 + params.run_stiffness_spread * rng.standard_normal())
    c = params.contact_damping_ns_per_m * (1 + params.run_damping_spread * rng.standard_normal())
    body = _body_response(rng, n_pads, mass, k_i, max(c, 1e-3), params)
    vib = _through_rod(body, params)
    reading = _sensor(rng, vib, wall_angle_deg, params)
    labels = (params.pads_total - n_pads).astype(np.int8)
    return reading.astype(np.float32), labels


def simulate(seed: int = 0, params: RobotParams | None = None):
    """All conditions × repeats. Returns a dict of arrays (the ``robot.npz`` layout)."""
    params = params or RobotParams()
    conditions = params.conditions()
    signals, labels, run_ids, cond_ids, loads, angles = [], [], [], [], [], []
    for cond, (load, angle) in enumerate(conditions):
        for rep in range(params.repeats):
            run = cond * params.repeats + rep
            rng = np.random.default_rng([seed, run])
            sig, lab = simulate_run(rng, load, angle, params)
            signals.append(sig)
            labels.append(lab)
            run_ids.append(run)
            cond_ids.append(cond)
            loads.append(load)
            angles.append(angle)
    return {
        "signals": np.stack(signals),
        "labels": np.stack(labels),
        "run": np.array(run_ids, dtype=np.int32),
        "condition": np.array(cond_ids, dtype=np.int32),
        "load_kg": np.array(loads, dtype=np.float32),
        "wall_angle_deg": np.array(angles, dtype=np.float32),
        "sample_rate_hz": np.float32(params.sample_rate_hz),
        "channels": np.array(["ax", "ay", "az"]),
        "class_names": np.array(LABELS),
        "seed": np.int64(seed),
    }
