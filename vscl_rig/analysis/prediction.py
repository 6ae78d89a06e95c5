"""Flutter- and divergence-speed prediction from identified modes below the critical speed (no ROS).

Each method takes the history of identified modes (airspeed, frequency, damping g and their standard
deviations, per tracked mode) and extrapolates to the airspeed where the system becomes unstable. They
use measured data only; the interval is a 95 % interval from a Monte Carlo propagation of the fit's
parameter covariance (residual-scaled, so that the scatter of the estimates counts, not only their
stated spread).

Methods
-------
- ``damping_extrapolation`` (velocity-damping fit): a weighted quadratic (linear with fewer points)
  fit of the critical mode's decay rate Re(p) = g omega/2 against the dynamic pressure (V^2) over the
  recent airspeeds, extrapolated to zero. (On the bkwd1 p-k curves, noise free, this reaches the
  flutter speed within 3.4 % from 0.9 x and 1.9 % from 0.95 x, where a quadratic of g against V is
  8 % and 4 % late: the flutter mode's damping first grows, then turns sharply.) Assumes the
  damping varies smoothly with airspeed; it cannot anticipate an abrupt ("hard", explosive) flutter
  whose damping turns steeply near the flutter speed, and it sees no static divergence (the damping
  of a diverging mode does not cross zero as an oscillation).
- ``flutter_margin`` (Zimmerman & Weissenburger 1964, "Prediction of flutter onset speed based on
  flight testing at subcritical speeds", J. Aircraft 1(4); assessed against the envelope-function,
  ARMA and Houbolt-Rainey methods by Sudha, Deodhare & Venkatraman 2020, "A comparative assessment of
  flutter prediction techniques", Aeronautical Journal): for the coupled pair of modes with roots
  ``-beta_i +/- i omega_i`` the Routh-derived margin

      F = [(w2^2 - w1^2)/2 + (b2^2 - b1^2)/2]^2 + 4 b1 b2 [(w2^2 + w1^2)/2 + 2((b1 + b2)/2)^2]
          - [((b2 - b1)/(b2 + b1)) (w2^2 - w1^2)/2 + 2((b1 + b2)/2)^2]^2

  is positive while stable, zero at flutter, and for a two-degree-of-freedom system quadratic in the
  dynamic pressure: a quadratic fit of F(q) (q = V^2 here; the density is constant in a tunnel ramp)
  extrapolated to F = 0. Assumes a binary (two-mode) flutter mechanism; it needs both modes of the pair
  identified at every airspeed used, and says nothing about a divergence.
- ``frequency_extrapolation`` (static divergence): for a mode softened by the airflow the stiffness
  term falls linearly with dynamic pressure, ``omega^2 ~ omega_0^2 (1 - q/q_D)``; a weighted straight
  line of the identified omega^2 against V^2, extrapolated to omega^2 = 0, gives the divergence speed
  (the frequency going to zero). It assumes a stiffness-driven softening; a coupled flutter pair whose
  frequencies converge also falls in frequency, so a divergence is reported only when the frequency
  itself has fallen by at least ``min_frequency_drop`` over the data and its extrapolated zero lies
  below every flutter prediction. The line is a model-form assumption (a coupled plate mode, or a
  biased identification of a slow, heavily damped mode, need not soften linearly in q far below the
  divergence): the interval pools the draws of the line with those of a quadratic in q.

Every method extrapolates only from estimates spanning at least ``min_q_span_fraction`` of the newest
dynamic pressure: the random error of an identified damping stays correlated over several windows, and
over a short stretch of airspeed such a wander passes for a trend.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

METHODS = ("damping_extrapolation", "flutter_margin", "frequency_extrapolation")


@dataclass(frozen=True)
class Prediction:
    """One method's prediction at one update.

    Attributes
    ----------
    method : one of :data:`METHODS`
    airspeed_m_s : airspeed at the time of the prediction
    predicted_m_s, low_m_s, high_m_s : predicted critical speed and its 95 % interval (NaN if none;
        ``high_m_s`` may be inf when some draws of the fit never reach the critical condition)
    kind : ``"flutter"``, ``"divergence"`` or ``"none"`` (no critical condition ahead in the data)
    based_on_m_s : airspeeds of the estimates used
    mode : the tracked mode (or pair, ``"a+b"``) the prediction is based on
    """

    method: str
    airspeed_m_s: float
    predicted_m_s: float
    low_m_s: float
    high_m_s: float
    kind: str
    based_on_m_s: tuple[float, ...] = ()
    mode: str = ""
    trend_score: float = float("nan")  # damping fit: slope at the newest airspeed / its standard deviation

    def to_json(self) -> dict:
        def num(x):
            return None if not np.isfinite(x) else round(float(x), 4)
        return {"airspeed_m_s": round(self.airspeed_m_s, 4), "method": self.method,
                "predicted_flutter_m_s": num(self.predicted_m_s), "low_m_s": num(self.low_m_s),
                "high_m_s": num(self.high_m_s), "kind": self.kind, "mode": self.mode,
                "based_on_m_s": [round(v, 2) for v in self.based_on_m_s]}


@dataclass
class PredictionSettings:
    """Settings of the prediction methods.

    Attributes
    ----------
    fit_span_m_s : only estimates within this airspeed span below the newest one are fitted
    min_points : fewest estimates (airspeed windows) a fit needs
    min_airspeed_spread_m_s : the fitted estimates must span at least this much airspeed
    max_extrapolation : predictions further than this factor above the newest airspeed are "none"
    n_draws : Monte Carlo draws of the fit parameters for the interval
    min_q_span_fraction : the fitted estimates must span at least this fraction of the newest dynamic
        pressure (V_max^2 - V_min^2 >= fraction x V_max^2): a fit over a short stretch of airspeed is
        extrapolated many times its own span, where a slow wander of the identified damping (its
        random error stays correlated over several windows) passes for a trend
    min_frequency_drop : fraction by which a mode's frequency must have fallen for a divergence
    g_floor : smallest standard deviation of g used in the weights (the random error of a window's
        estimate is rarely below it)
    seed : of the Monte Carlo draws (predictions are reproducible)
    overlap : estimates per independent record (the window length over the update step for
        overlapping sliding windows): their errors are correlated, so the fit's covariance is scaled
        by it (1 = independent estimates)
    """

    fit_span_m_s: float = 40.0
    min_points: int = 6
    min_airspeed_spread_m_s: float = 4.0
    min_q_span_fraction: float = 0.25
    max_extrapolation: float = 1.5
    n_draws: int = 400
    min_frequency_drop: float = 0.1
    g_floor: float = 0.002
    seed: int = 12345
    overlap: float = 1.0
    extra: dict = field(default_factory=dict)


def _weighted_fit(x: np.ndarray, y: np.ndarray, sd: np.ndarray, degree: int, overlap: float = 1.0
                  ) -> tuple[np.ndarray, np.ndarray] | None:
    """Weighted polynomial least squares: (coefficients highest power first, covariance) or None."""
    w = 1.0 / np.maximum(sd, 1e-300) ** 2
    design = np.vander(x, degree + 1)
    normal = design.T @ (w[:, None] * design)
    try:
        cov = np.linalg.inv(normal)
    except np.linalg.LinAlgError:
        return None
    coef = cov @ design.T @ (w * y)
    dof = x.size - degree - 1
    if dof > 0:
        chi2 = float(np.sum(w * (y - design @ coef) ** 2)) / dof
        cov = cov * max(1.0, chi2)  # the scatter counts when it exceeds the stated spread
    return coef, cov * max(1.0, overlap)


def _draws(rng: np.random.Generator, coef: np.ndarray, cov: np.ndarray, n: int) -> np.ndarray:
    """Draws of fit parameters from their normal distribution (the fit itself where cov is singular)."""
    if np.all(np.linalg.eigvalsh(cov) > 0):
        return rng.multivariate_normal(coef, cov, n, method="cholesky")
    return np.tile(coef, (n, 1))


def _first_root_above(coefs: np.ndarray, x0: float, x_max: float, rising: bool) -> np.ndarray:
    """For each row of polynomial coefficients (highest power first, degree 1 or 2), the smallest root
    x >= x0 below x_max where the polynomial crosses zero upwards (``rising``) or downwards; NaN where
    there is none, or where the fit is already past zero at x0 (the newest estimates say stable, so
    such a fit contradicts its own data: no prediction; closed form, vectorised)."""
    c = np.atleast_2d(np.asarray(coefs, dtype=float))
    if c.shape[1] == 2:
        c = np.column_stack([np.zeros(c.shape[0]), c])
    a, b, cc = c[:, 0], c[:, 1], c[:, 2]
    sign = 1.0 if rising else -1.0
    with np.errstate(divide="ignore", invalid="ignore"):
        disc = b * b - 4 * a * cc
        sq = np.sqrt(np.where(disc >= 0, disc, np.nan))
        quad = np.abs(a) > 1e-14 * (np.abs(b) + np.abs(cc))
        r1 = np.where(quad, (-b - sq) / (2 * a), -cc / b)
        r2 = np.where(quad, (-b + sq) / (2 * a), np.nan)
    out = np.full(c.shape[0], np.nan)
    for r in (r2, r1):  # keep the smaller admissible root
        with np.errstate(invalid="ignore"):  # NaN roots (none there) stay NaN
            slope = 2 * a * r + b
        ok = np.isfinite(r) & (r >= x0) & (r <= x_max) & (sign * slope > 0)
        out = np.where(ok & ~(out <= r), r, out)
    past = sign * (a * x0 * x0 + b * x0 + cc) >= 0
    return np.where(past, np.nan, out)


def _interval(best: float, draws: np.ndarray, airspeed: float, to_speed) -> tuple[float, float, float]:
    """(predicted, low, high) speeds from the root of the mean fit and the draws' roots (NaN = none)."""
    frac_none = float(np.mean(~np.isfinite(draws)))
    finite = draws[np.isfinite(draws)]
    if not np.isfinite(best) or finite.size < 0.5 * draws.size:
        return np.nan, np.nan, np.nan
    low = float(to_speed(np.percentile(finite, 2.5 / (1 - frac_none)) if frac_none < 0.975 else finite.min()))
    high = np.inf if frac_none > 0.025 else float(to_speed(np.percentile(finite, 97.5)))
    return float(to_speed(best)), max(low, airspeed) if np.isfinite(low) else low, high


def _too_little(v: np.ndarray, settings: PredictionSettings) -> bool:
    """Whether the estimates at airspeeds ``v`` are too few, or span too little airspeed or dynamic
    pressure, for an extrapolation (see :class:`PredictionSettings`)."""
    if v.size < settings.min_points or np.ptp(v) < settings.min_airspeed_spread_m_s:
        return True
    return float(v.max() ** 2 - v.min() ** 2) < settings.min_q_span_fraction * float(v.max()) ** 2


def _recent(v: np.ndarray, settings: PredictionSettings) -> np.ndarray:
    return v >= v.max() - settings.fit_span_m_s


def damping_extrapolation(v: np.ndarray, g: np.ndarray, g_std: np.ndarray, airspeed_m_s: float,
                          settings: PredictionSettings, mode: str = "",
                          frequency_hz: np.ndarray | None = None) -> Prediction:
    """Velocity-damping fit of one mode extrapolated to zero damping (see the module docstring).

    With ``frequency_hz`` the fitted quantity is the decay rate ``Re(p) = g omega / 2`` (1/s) against
    the dynamic pressure (V^2), else g against V; a quadratic with at least ``min_points + 2``
    estimates, a straight line with fewer.
    """
    v, g, g_std = (np.asarray(a, dtype=float) for a in (v, g, g_std))
    keep = _recent(v, settings) if v.size else np.zeros(0, bool)
    v, g, sd = v[keep], g[keep], np.hypot(g_std[keep], settings.g_floor)
    none = Prediction("damping_extrapolation", airspeed_m_s, np.nan, np.nan, np.nan, "none",
                      tuple(v.tolist()), mode)
    if _too_little(v, settings):
        return none
    if frequency_hz is not None:
        half_omega = np.pi * np.asarray(frequency_hz, dtype=float)[keep]
        y, sd = g * half_omega, sd * half_omega
        x, scale = v**2, float(np.mean(v**2))
        to_speed = lambda x_: float(np.sqrt(max((x_ + 1.0) * scale, 0.0)))  # noqa: E731
        x = x / scale - 1.0
        start = max(airspeed_m_s, float(v.max())) ** 2 / scale - 1.0
        x_max = (settings.max_extrapolation * airspeed_m_s) ** 2 / scale - 1.0
    else:
        scale = float(np.mean(v))
        y, x = g, v / scale - 1.0
        to_speed = lambda x_: float((x_ + 1.0) * scale)  # noqa: E731
        start = max(airspeed_m_s, float(v.max())) / scale - 1.0
        x_max = settings.max_extrapolation * airspeed_m_s / scale - 1.0
    degree = 2 if v.size >= settings.min_points + 2 else 1
    fit = _weighted_fit(x, y, sd, degree, settings.overlap)
    if fit is None:
        return none
    coef, cov = fit
    rng = np.random.default_rng(settings.seed)
    draws = _draws(rng, coef, cov, settings.n_draws)
    best = _first_root_above(coef, start, x_max, rising=True)[0]
    roots = _first_root_above(draws, start, x_max, rising=True)
    pred, low, high = _interval(best, roots, airspeed_m_s, to_speed)
    kind = "flutter" if np.isfinite(pred) else "none"
    x_new = float(x.max())
    grad = np.array([2 * x_new, 1.0, 0.0]) if degree == 2 else np.array([1.0, 0.0])
    slope = float(grad @ coef)
    score = slope / float(np.sqrt(max(grad @ cov @ grad, 1e-300)))
    return Prediction("damping_extrapolation", airspeed_m_s, pred, low, high, kind, tuple(v.tolist()), mode,
                      score)


def zimmerman_weissenburger_margin(beta1, omega1, beta2, omega2):
    """Flutter margin F of a two-mode system with roots -beta_i +/- i omega_i (Zimmerman &
    Weissenburger 1964, their eq. for F from Routh's criterion); arrays broadcast."""
    b1, w1, b2, w2 = (np.asarray(a, dtype=float) for a in (beta1, omega1, beta2, omega2))
    half_dw2 = 0.5 * (w2**2 - w1**2)
    half_sw2 = 0.5 * (w2**2 + w1**2)
    bsum_sq = 2.0 * (0.5 * (b1 + b2)) ** 2
    return ((half_dw2 + 0.5 * (b2**2 - b1**2)) ** 2 + 4.0 * b1 * b2 * (half_sw2 + bsum_sq)
            - ((b2 - b1) / (b2 + b1) * half_dw2 + bsum_sq) ** 2)


def _roots_of(frequency_hz, g):
    """(beta, omega) of the continuous roots -beta +/- i omega from frequency (Hz) and g = 2 Re(p)/Im(p)."""
    omega = 2 * np.pi * np.asarray(frequency_hz, dtype=float)
    return -0.5 * np.asarray(g, dtype=float) * omega, omega


def flutter_margin(v, f1, f1_std, g1, g1_std, f2, f2_std, g2, g2_std, airspeed_m_s: float,
                   settings: PredictionSettings, mode: str = "") -> Prediction:
    """Zimmerman-Weissenburger flutter margin F(q) of the coupled pair, fitted and extrapolated to 0.

    Each argument is an array over the windows where both modes were identified. The spread of F in a
    window comes from Monte Carlo draws of the two modes' frequency and damping; F is scaled by the
    square of the pair's mean omega^2 for conditioning.
    """
    arrays = [np.asarray(a, dtype=float) for a in (v, f1, f1_std, g1, g1_std, f2, f2_std, g2, g2_std)]
    v = arrays[0]
    keep = _recent(v, settings) if v.size else np.zeros(0, bool)
    v, f1, f1_std, g1, g1_std, f2, f2_std, g2, g2_std = (a[keep] for a in arrays)
    none = Prediction("flutter_margin", airspeed_m_s, np.nan, np.nan, np.nan, "none", tuple(v.tolist()), mode)
    if _too_little(v, settings):
        return none
    rng = np.random.default_rng(settings.seed)
    scale = (np.mean((2 * np.pi * np.concatenate([f1, f2])) ** 2)) ** 2
    b1, w1 = _roots_of(f1, g1)
    b2, w2 = _roots_of(f2, g2)
    F = zimmerman_weissenburger_margin(b1, w1, b2, w2) / scale
    n = 200
    sd1 = np.hypot(g1_std, settings.g_floor)
    sd2 = np.hypot(g2_std, settings.g_floor)
    sb1, sw1 = _roots_of(f1 + f1_std * rng.standard_normal((n, v.size)), g1 + sd1 * rng.standard_normal((n, v.size)))
    sb2, sw2 = _roots_of(f2 + f2_std * rng.standard_normal((n, v.size)), g2 + sd2 * rng.standard_normal((n, v.size)))
    F_sd = np.std(zimmerman_weissenburger_margin(sb1, sw1, sb2, sw2) / scale, axis=0)
    F_sd = np.maximum(F_sd, 1e-6 * np.max(np.abs(F)))
    q = v**2
    q0 = float(np.mean(q))
    qs = q0  # fit in q/q0 - 1 (conditioning)
    degree = 2 if v.size >= settings.min_points + 2 else 1
    fit = _weighted_fit(q / qs - 1.0, F, F_sd, degree, settings.overlap)
    if fit is not None and degree == 2 and abs(fit[0][0]) < 2.0 * np.sqrt(fit[1][0, 0]):
        # the curvature is not resolved by the data (noisy F): the straight line, whose
        # extrapolation of a margin that falls ever faster errs late, and whose interval says so
        fit = _weighted_fit(q / qs - 1.0, F, F_sd, 1, settings.overlap)
    if fit is None:
        return none
    coef, cov = fit
    draws = _draws(rng, coef, cov, settings.n_draws)
    start = max(airspeed_m_s, float(v.max())) ** 2 / qs - 1.0
    x_max = (settings.max_extrapolation * airspeed_m_s) ** 2 / qs - 1.0
    best = _first_root_above(coef, start, x_max, rising=False)[0]
    roots = _first_root_above(draws, start, x_max, rising=False)
    pred, low, high = _interval(best, roots, airspeed_m_s, lambda x: float(np.sqrt(max((x + 1.0) * qs, 0.0))))
    kind = "flutter" if np.isfinite(pred) else "none"
    return Prediction("flutter_margin", airspeed_m_s, pred, low, high, kind, tuple(v.tolist()), mode)


def frequency_extrapolation(v, f, f_std, airspeed_m_s: float, settings: PredictionSettings,
                            mode: str = "") -> Prediction:
    """Static-divergence prediction: weighted line of omega^2 against V^2 extrapolated to omega^2 = 0.

    Reports kind ``divergence`` when the mode's frequency has fallen by ``min_frequency_drop`` over the
    fitted data and the line reaches zero within ``max_extrapolation`` x the airspeed, else ``none``.
    The predicted speed is the line's root; the interval pools the draws of the line and (with at least
    ``min_points + 2`` estimates) of a quadratic in q, open above where more than 2.5 % of them never
    reach zero.
    """
    v, f, f_std = (np.asarray(a, dtype=float) for a in (v, f, f_std))
    keep = _recent(v, settings) if v.size else np.zeros(0, bool)
    v, f, f_std = v[keep], f[keep], f_std[keep]
    none = Prediction("frequency_extrapolation", airspeed_m_s, np.nan, np.nan, np.nan, "none",
                      tuple(v.tolist()), mode)
    if _too_little(v, settings):
        return none
    order = np.argsort(v)
    lo_f = float(np.median(f[order][:3]))
    hi_f = float(np.median(f[order][-3:]))
    if hi_f > (1.0 - settings.min_frequency_drop) * lo_f:
        return none
    y = f**2
    sd = np.maximum(2 * f * np.maximum(f_std, 0.002 * f), 1e-12)
    q = v**2
    qs = float(np.mean(q))
    fit = _weighted_fit(q / qs - 1.0, y / lo_f**2, sd / lo_f**2, 1, settings.overlap)
    if fit is None:
        return none
    coef, cov = fit
    rng = np.random.default_rng(settings.seed)
    start = max(airspeed_m_s, float(v.max())) ** 2 / qs - 1.0
    x_max = (settings.max_extrapolation * airspeed_m_s) ** 2 / qs - 1.0
    best = _first_root_above(coef, start, x_max, rising=False)[0]
    roots = _first_root_above(_draws(rng, coef, cov, settings.n_draws), start, x_max, rising=False)
    to_speed = lambda x: float(np.sqrt(max((x + 1.0) * qs, 0.0)))  # noqa: E731
    pred, low, high = _interval(best, roots, airspeed_m_s, to_speed)
    if np.isfinite(pred) and v.size >= settings.min_points + 2:
        # model-form uncertainty: the omega^2 line is the single-degree-of-freedom law; the interval
        # also holds the roots of a quadratic in q (equal weight), which a softening that is not yet
        # linear in q (the coupled plate mode far below its divergence) needs
        quad = _weighted_fit(q / qs - 1.0, y / lo_f**2, sd / lo_f**2, 2, settings.overlap)
        if quad is not None:
            both = np.concatenate([roots, _first_root_above(_draws(rng, *quad, settings.n_draws), start, x_max,
                                                            rising=False)])
            mixed = _interval(best, both, airspeed_m_s, to_speed)
            # most quadratic draws never reach zero: the line's lower bound, open above
            low, high = mixed[1:] if np.isfinite(mixed[0]) else (low, np.inf)
    kind = "divergence" if np.isfinite(pred) else "none"
    return Prediction("frequency_extrapolation", airspeed_m_s, pred, low, high, kind, tuple(v.tolist()), mode)
