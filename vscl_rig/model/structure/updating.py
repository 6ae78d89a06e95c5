"""Model updating: a plate's material constants fitted to measured natural frequencies (a vibration test).

An equivalent plate of a real test article (a wooden wing with holes, a built-up structure) has no
constants of its own to look up: they are identified from the article's ground vibration test. This module
does that for a plate config: chosen fields of one material (E1, E2, G12 ...) are scaled so that the plate's
natural frequencies match measured ones, optionally after setting the density so that the plate weighs the
article's measured mass. Each measured frequency is matched to the same mode throughout the fit (by the
modal assurance criterion against the starting plate's modes, so a bending and a torsion mode that cross
keep their identities). Two criteria on the relative frequency errors: their sum of squares (``"lsq"``, the
default), or the largest of them (``"max"``, a minimax fit: what a target such as "every frequency within
3 %" asks; the least-squares solution is its start).

What a fit gives is a calibration: the frequencies it was fitted to are no longer a validation of the model;
a flutter speed computed with it is still a prediction (docs/agard445.md, "A plate identified from the
measured frequencies").

Hand-written around :func:`scipy.optimize.least_squares` (trust-region reflective, bounded, finite-difference
Jacobian), :func:`scipy.optimize.minimize` (SLSQP on the minimax problem's epigraph form: minimise t subject
to -t <= r_i <= t) and :func:`scipy.optimize.linear_sum_assignment` (the mode matching): no library updates a plate
config.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares, linear_sum_assignment, minimize

from vscl_rig.errors import ConfigError
from vscl_rig.model.config import IsotropicMaterial, PlateConfig, plate_config_from_dict
from vscl_rig.model.structure.assembly import build_structural_model, plate_mass_kg, plate_mesh

#: Fields of an orthotropic material that a fit may scale (an isotropic one: E_Pa, nu, rho_kg_m3).
FITTABLE = ("E1_Pa", "E2_Pa", "G12_Pa", "G13_Pa", "G23_Pa", "nu12", "rho_kg_m3", "E_Pa", "nu")
#: A fitted field stays within this factor of its starting value.
MAX_FACTOR = 4.0
#: Extra modes solved beyond the fitted ones, so that a mode that moves down past another is still found.
EXTRA_MODES = 3
#: Fit criteria on the relative frequency errors: sum of squares, largest magnitude.
CRITERIA = ("lsq", "max")


@dataclass(frozen=True)
class FrequencyFit:
    """Result of :func:`fit_frequencies`.

    Attributes
    ----------
    config : the updated plate config
    material : the material whose fields were fitted
    parameters : {field: (starting value, fitted value)}
    target_hz, start_hz, fitted_hz : (n,) measured, starting and fitted frequencies of the matched modes
    modes : (n,) index of the plate mode matched to each measured frequency (in the fitted plate)
    mac : (n,) MAC of each matched mode against the starting plate's
    mass_kg : (starting plate mass, fitted plate mass)
    evaluations : modal solutions the fit took
    criterion : ``"lsq"`` or ``"max"`` (see the module docstring)
    """

    config: PlateConfig
    material: str
    parameters: dict[str, tuple[float, float]]
    target_hz: np.ndarray
    start_hz: np.ndarray
    fitted_hz: np.ndarray
    modes: np.ndarray
    mac: np.ndarray
    mass_kg: tuple[float, float]
    evaluations: int
    notes: list[str] = field(default_factory=list)
    criterion: str = "lsq"

    @property
    def start_error(self) -> np.ndarray:
        return self.start_hz / self.target_hz - 1.0

    @property
    def fitted_error(self) -> np.ndarray:
        return self.fitted_hz / self.target_hz - 1.0

    def table_lines(self) -> list[str]:
        """The fitted fields (start -> fitted) and the per-mode table, one line each (printed by the CLI and
        the AGARD script, written at the top of a fitted config)."""
        lines = [f"{name:>10}: {a:.6g} -> {b:.6g} (x{b / a:.4f})" for name, (a, b) in self.parameters.items()]
        lines.append(f"{'mode':>4} {'measured':>9} {'start':>9} {'err':>8} {'fitted':>9} {'err':>8} {'MAC':>6}")
        lines += [f"{i + 1:>4} {self.target_hz[i]:9.3f} {self.start_hz[i]:9.3f} {100 * self.start_error[i]:+7.2f}% "
                  f"{self.fitted_hz[i]:9.3f} {100 * self.fitted_error[i]:+7.2f}% {self.mac[i]:6.3f}"
                  for i in range(self.target_hz.size)]
        lines.append(f"plate mass {self.mass_kg[0]:.4f} -> {self.mass_kg[1]:.4f} kg")
        worst = float(np.max(np.abs(self.fitted_error)))
        rms = float(np.sqrt(np.mean(self.fitted_error**2)))
        lines.append(f"criterion {self.criterion}: largest error {100 * worst:.2f} %, rms {100 * rms:.2f} %")
        return lines

    def as_dict(self) -> dict:
        return {"material": self.material, "parameters": {k: {"start": a, "fitted": b, "factor": b / a}
                                                           for k, (a, b) in self.parameters.items()},
                "target_hz": self.target_hz.tolist(), "start_hz": self.start_hz.tolist(),
                "fitted_hz": self.fitted_hz.tolist(), "start_error": self.start_error.tolist(),
                "fitted_error": self.fitted_error.tolist(), "modes": self.modes.tolist(), "mac": self.mac.tolist(),
                "mass_kg": {"start": self.mass_kg[0], "fitted": self.mass_kg[1]}, "evaluations": self.evaluations,
                "criterion": self.criterion, "notes": self.notes}


def with_material(config: PlateConfig, material: str, values: dict[str, float]) -> PlateConfig:
    """The config with fields of ``material`` set to ``values`` (validated: ConfigError if invalid)."""
    data = config.model_dump(mode="json")
    data["materials"][material].update(values)
    return plate_config_from_dict(data, f"<{config.name} with {material} updated>")


def with_density_for_mass(config: PlateConfig, mass_kg: float, mesh: tuple[int, int] | None = None,
                          materials=None) -> tuple[PlateConfig, float]:
    """The densities of ``materials`` (default: every one) scaled by one factor, that of ``mass_kg`` over the
    plate's mass on the structural mesh used; and that mass before the scaling [kg]. With every material
    scaled the plate then weighs ``mass_kg``; with some, only if the others' share is right."""
    mass = plate_mass_kg(*plate_mesh(config, mesh))
    factor = mass_kg / mass
    for name in config.materials if materials is None else materials:
        config = with_material(config, name, {"rho_kg_m3": config.materials[name].rho_kg_m3 * factor})
    return config, mass


def _checked(config: PlateConfig, target_hz, parameters, material: str | None, mass_kg: float | None,
             criterion: str):
    if criterion not in CRITERIA:
        raise ConfigError(f"fit: criterion {criterion!r}: one of {list(CRITERIA)}")
    target = np.atleast_1d(np.asarray(target_hz, dtype=float))
    if target.ndim != 1 or target.size == 0:
        raise ConfigError("fit: give at least one measured frequency")
    for i, f in enumerate(target):
        if not (np.isfinite(f) and f > 0):
            raise ConfigError(f"fit: measured frequency {i + 1} = {float(f)!r}: must be a positive number")
    if material is None:
        if len(config.materials) != 1:
            raise ConfigError(f"fit: {config.name} has materials {sorted(config.materials)}: name the one to fit")
        material = next(iter(config.materials))
    if material not in config.materials:
        raise ConfigError(f"fit: material {material!r} is not in {config.name} (it has {sorted(config.materials)})")
    mat = config.materials[material]
    names = list(parameters)
    if not names:
        raise ConfigError("fit: give at least one material field to fit")
    own = set(type(mat).model_fields)
    for name in names:
        if name not in FITTABLE or name not in own:
            kind = "isotropic" if isinstance(mat, IsotropicMaterial) else "orthotropic"
            allowed = [f for f in FITTABLE if f in own]
            raise ConfigError(f"fit: {name!r} is not a field of the {kind} material {material!r} that can be "
                              f"fitted (one of {allowed})")
    if len(set(names)) != len(names):
        raise ConfigError(f"fit: a field is named twice in {names}")
    if mass_kg is not None and not (np.isfinite(mass_kg) and mass_kg > 0):
        raise ConfigError(f"fit: measured mass {mass_kg!r} kg: must be a positive number")
    if mass_kg is not None and "rho_kg_m3" in names:
        raise ConfigError("fit: the measured mass sets the density; do not fit rho_kg_m3 as well")
    return target, material, names


def fit_frequencies(config: PlateConfig, target_hz, parameters=("E1_Pa", "E2_Pa", "G12_Pa"),
                    material: str | None = None, mass_kg: float | None = None,
                    mesh: tuple[int, int] | None = None, tie_shear: bool = True,
                    criterion: str = "lsq") -> FrequencyFit:
    """Scale material fields of ``config`` so that its first modes have the frequencies ``target_hz``.

    Parameters
    ----------
    config : PlateConfig
    target_hz : (n,) measured natural frequencies, in the order of the starting plate's first n modes
    parameters : material fields to scale (see :data:`FITTABLE`)
    material : which material (default: the config's only one)
    mass_kg : the article's measured mass: the density is scaled once, before the fit, so that the plate
        weighs it (the frequencies are then fitted with the stiffnesses alone)
    mesh : structural mesh override
    tie_shear : when G12 is fitted, G13 and G23 follow it by the same factor (the usual assumption when only
        G12 is known; False keeps them fixed)
    criterion : ``"lsq"`` (sum of squares of the relative errors) or ``"max"`` (the largest of them)

    Raises
    ------
    ConfigError
        A bad frequency, material, field or mass, naming it; a fit that leaves a mode unmatched.
    """
    target, material, names = _checked(config, target_hz, parameters, material, mass_kg, criterion)
    n = target.size
    notes: list[str] = []
    start_config = config
    if mass_kg is not None:
        config, start_mass = with_density_for_mass(config, mass_kg, mesh, materials=[material])
        rho = config.materials[material].rho_kg_m3
        notes.append(f"density of {material} set to {rho:.6g} kg/m^3 so that the plate weighs {mass_kg:g} kg")
        if len(config.materials) > 1:
            notes.append("only the fitted material's density was scaled: the mass is matched only if the other "
                         "materials' share is right")
    base = build_structural_model(config, n_modes=n + EXTRA_MODES, mesh=mesh)
    if mass_kg is None:
        start_mass = plate_mass_kg(base.config, base.mesh)
    start_hz = _matched(base, base, n)[0]
    values0 = config.materials[material].model_dump()
    tied = [g for g in ("G13_Pa", "G23_Pa") if tie_shear and "G12_Pa" in names and g not in names and g in values0]
    evaluations = 0

    def model_at(log_factor: np.ndarray):
        nonlocal evaluations
        evaluations += 1
        factors = dict(zip(names, np.exp(log_factor), strict=True))
        update = {name: values0[name] * factors[name] for name in names}
        update.update({g: values0[g] * factors["G12_Pa"] for g in tied})
        try:
            trial = with_material(config, material, update)
        except ConfigError:
            return None, None  # e.g. a Poisson ratio that makes the material indefinite: the step is refused
        return trial, build_structural_model(trial, n_modes=n + EXTRA_MODES, mesh=mesh)

    solved: dict[tuple[float, ...], np.ndarray] = {}  # the minimax's constraint evaluations repeat points

    def residual(log_factor: np.ndarray) -> np.ndarray:
        key = tuple(float(v) for v in log_factor)
        if key not in solved:
            _, sm = model_at(log_factor)
            solved[key] = np.full(n, 10.0) if sm is None else _matched(sm, base, n)[0] / target - 1.0
        return solved[key]

    bound = np.log(MAX_FACTOR)
    solution = least_squares(residual, np.zeros(len(names)), bounds=(-bound, bound), x_scale=1.0,
                             diff_step=1e-4, xtol=1e-10, ftol=1e-12, gtol=1e-12, max_nfev=200)
    x = solution.x
    if criterion == "max":
        x = _minimax(residual, x, bound)
    fitted_config, fitted = model_at(x)
    if fitted_config is None or fitted is None:
        raise ConfigError("fit: the fitted constants do not make a valid material")
    fitted_hz, modes, mac = _matched(fitted, base, n)
    if np.any(mac < 0.7):
        raise ConfigError(f"fit: plate mode(s) {(modes[mac < 0.7] + 1).tolist()} no longer resemble the starting "
                          f"plate's (MAC {np.round(mac[mac < 0.7], 2).tolist()}): the fit changed the modes' nature")
    at_bound = [name for name, xi in zip(names, x, strict=True) if abs(abs(xi) - bound) < 1e-6]
    if at_bound:
        notes.append(f"{at_bound} reached the x{MAX_FACTOR:g} bound of the fit")
    if tied:
        notes.append(f"{tied} scaled with G12_Pa")
    start_values = start_config.materials[material].model_dump()
    fitted_values = fitted_config.materials[material].model_dump()
    changed = [*names, *tied] + (["rho_kg_m3"] if mass_kg is not None else [])
    return FrequencyFit(config=fitted_config, material=material,
                        parameters={k: (float(start_values[k]), float(fitted_values[k])) for k in changed},
                        target_hz=target, start_hz=start_hz, fitted_hz=fitted_hz, modes=modes, mac=mac,
                        mass_kg=(start_mass, plate_mass_kg(fitted.config, fitted.mesh)),
                        evaluations=evaluations, notes=notes, criterion=criterion)


def _minimax(residual, x0: np.ndarray, bound: float) -> np.ndarray:
    """The bounded log-factors that minimise max |residual|, from ``x0``: SLSQP on the epigraph form
    (variables x and t; minimise t with t - r_i >= 0 and t + r_i >= 0). The start is kept if SLSQP does
    not improve on it (a non-smooth problem: a mode switch or a refused step can stop it)."""
    k = x0.size
    start = float(np.max(np.abs(residual(x0))))
    gradient = np.zeros(k + 1)
    gradient[-1] = 1.0
    result = minimize(lambda z: z[-1], np.append(x0, start), jac=lambda z: gradient, method="SLSQP",
                      bounds=[(-bound, bound)] * k + [(0.0, None)],
                      constraints=[{"type": "ineq",
                                    "fun": lambda z: np.concatenate([z[-1] - residual(z[:-1]),
                                                                     z[-1] + residual(z[:-1])])}],
                      options={"ftol": 1e-10, "maxiter": 100, "eps": 1e-4})
    x = np.clip(result.x[:-1], -bound, bound)
    return x if float(np.max(np.abs(residual(x)))) < start else x0


def _matched(sm, reference, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(frequencies, mode indices, MAC) of the modes of ``sm`` matched one to one to the first ``n`` of
    ``reference`` (same mesh), by the largest total mass-weighted MAC."""
    phi, ref = sm.phi_free, reference.phi_free[:, :n]
    cross = ref.T @ (sm.M @ phi)  # (n, m): both mass-normalised on nearly the same mass matrix
    norms = np.outer(np.einsum("ij,ij->j", ref, sm.M @ ref), np.einsum("ij,ij->j", phi, sm.M @ phi))
    mac = cross**2 / norms
    rows, cols = linear_sum_assignment(-mac)
    order = np.argsort(rows)
    cols = cols[order]
    return sm.frequencies_hz[cols], cols, mac[rows[order], cols]
