"""Test helpers for the rig: a small synthetic plant model and real-process ROS helpers.

The synthetic model stands in for the bkwd1 model file until ``vscl_rig.model.build`` exists: two
modes, one aerodynamic lag, a bending-torsion-like coupling that flutters inside the airspeed range,
and a gain schedule computed with python-control ``control.place`` on the lag-residualised
(frozen) design model, with the rig's default rule (reflect unstable poles, then shift by sigma).
It is a fixture, not part of the package.
"""

from __future__ import annotations

import numpy as np

from vscl_rig.model.plant import ControllerSchedule, PlantModel


def residualised_design_model(model: PlantModel, airspeed_m_s: float) -> tuple[np.ndarray, np.ndarray]:
    """2n-state design model at V: the lag states residualised (x_lag' = 0).

    Returns ``(A_d, B_d)`` with ``B_d`` the actuator-voltage columns only.
    """
    n2 = 2 * model.n_modes
    A = model.state_matrix(airspeed_m_s)
    B = model.input_matrix()[:, : model.n_actuators]
    A11, A12, A21, A22 = A[:n2, :n2], A[:n2, n2:], A[n2:, :n2], A[n2:, n2:]
    if A22.size == 0:
        return A11, B[:n2]
    A22_inv = np.linalg.inv(A22)
    return A11 - A12 @ A22_inv @ A21, B[:n2] - A12 @ A22_inv @ B[n2:]


def flutter_speed(model: PlantModel, tol_m_s: float = 1e-4) -> float | None:
    """Lowest airspeed in the model's range where max Re(eig A(V)) crosses zero (bisection)."""
    lo, hi = model.airspeed_range_m_s
    grid = np.linspace(lo, hi, 201)
    growth = [np.max(np.linalg.eigvals(model.state_matrix(v)).real) for v in grid]
    for i in range(1, grid.size):
        if growth[i - 1] < 0 <= growth[i]:
            a, b = grid[i - 1], grid[i]
            while b - a > tol_m_s:
                mid = 0.5 * (a + b)
                if np.max(np.linalg.eigvals(model.state_matrix(mid)).real) < 0:
                    a = mid
                else:
                    b = mid
            return 0.5 * (a + b)
    return None


def design_schedule(model: PlantModel, airspeeds_m_s: np.ndarray, sigma_1_s: float = 20.0,
                    observer_shift_1_s: float = 60.0) -> ControllerSchedule:
    """Pole-placement gains and observer gains on the design model at each scheduled airspeed."""
    import control

    As, Bs, Ks, Ls = [], [], [], []
    n = model.n_modes
    C = np.zeros((model.n_sensors, 2 * n))
    C[:, :n] = model.sensor_output
    for v in airspeeds_m_s:
        A_d, B_d = residualised_design_model(model, float(v))
        poles = np.linalg.eigvals(A_d)
        placed = -np.abs(poles.real) - sigma_1_s + 1j * poles.imag  # SPEC 6: reflect, then shift
        K = np.asarray(control.place(A_d, B_d, placed))
        L = np.asarray(control.place(A_d.T, C.T, placed - observer_shift_1_s)).T
        As.append(A_d)
        Bs.append(B_d)
        Ks.append(K)
        Ls.append(L)
    return ControllerSchedule(airspeeds_m_s=np.asarray(airspeeds_m_s, float), design_A=np.array(As),
                              design_B=np.array(Bs), design_C=C, K=np.array(Ks), L=np.array(Ls))


def build_synthetic_model() -> PlantModel:
    """Two modes (6 and 18 Hz), one lag, flutter near 220 m/s, range 50-300 m/s, 1 actuator, 1 sensor."""
    frequencies_hz = np.array([6.0, 18.0])
    omega = 2 * np.pi * frequencies_hz
    a0 = np.array([[0.05, 0.225], [-0.30, -0.1]])
    a1 = np.array([[-0.6, 0.1], [-0.1, -1.2]])
    a2 = np.diag([-0.01, -0.01])
    a3 = np.array([[0.05, 0.02], [-0.02, 0.05]])
    tip_row = np.array([0.5, -0.35])  # about 0.2 mm static tip deflection per N, like bkwd1
    k_table = np.array([0.02, 0.1, 0.5, 1.0])
    lag_roots = np.array([0.3])
    rfa = np.stack([a0, a1, a2, a3])
    qhh = np.array([a0 + a1 * (1j * k) + a2 * (1j * k) ** 2 + a3 * (1j * k) / (1j * k + lag_roots[0])
                    for k in k_table])
    model = PlantModel(
        plate_name="synthetic2", frequencies_hz=frequencies_hz, modal_stiffness=np.diag(omega**2),
        actuator_input=np.array([[8e-4], [-7.4e-3]]),  # 1000 V ~ 1.6 N (mode 1), 21 N (mode 2) at the tip
        sensor_output=np.array([[500.0, -2000.0]]), tip_force_input=tip_row.copy(),
        tip_displacement_row=tip_row, tip_position_m=np.array([0.25, 0.4]), air_density_kg_m3=1.225,
        reference_chord_m=0.3, mach=0.5, k_table=k_table, qhh_table=qhh, lag_roots=lag_roots,
        rfa_coeffs=rfa, airspeed_range_m_s=(50.0, 300.0), voltage_limit_v=1000.0,
    )
    model.flutter_speed_m_s = flutter_speed(model)
    model.schedule = design_schedule(model, np.linspace(50.0, 300.0, 26))
    return model
