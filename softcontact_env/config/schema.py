"""The scenario's schema: typed, frozen, validated configuration for every part of a softcontact scenario.

Every quantity is SI (m, s, N, Pa, N/m, Hz) and says its unit in its name. Configs are built
from plain dictionaries (YAML files in ``configs/scenarios/``) with :func:`from_dict`, which
rejects unknown keys, and each dataclass validates its values in ``__post_init__``. Bad input
raises :class:`ValueError` naming the field (as a dotted path such as ``tissue.patches[1].
youngs_modulus_pa``) and the offending value; nothing is silently clamped.

Defaults come from the paper (Wijayarathne & Hammond; its equations and parameters are in
``docs/physics.md``) where it gives a value, and are marked "(chosen)" where it does not.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from softcontact_env.config.codec import _fail, _is_number

__all__ = [
    "PatchConfig",
    "LayerConfig",
    "NoduleConfig",
    "TissueConfig",
    "MotionConfig",
    "ProbeConfig",
    "ToolConfig",
    "SensorConfig",
    "ImagingConfig",
    "EcgConfig",
    "FilterConfig",
    "RobotConfig",
    "TaskConfig",
    "RandomTissueConfig",
    "ScenarioConfig",
]

CONTACT_LAWS = ("linear", "hertz", "hunt_crossley")

PATCH_SHAPES = ("rectangle", "ellipse", "gaussian")
MOTION_KINDS = ("static", "sinusoid", "physiological")
MODE_SHAPES = ("uniform", "membrane")
MEMBRANE_SHAPES = ("rectangle", "circle")


#: plausibility bounds (chosen): beyond them the analytic contact laws and the 1 kHz loop
#: describe nothing physical. 1 GPa is stiffer than any soft tissue or silicone (cortical
#: bone is ~10-20 GPa); 5 cm is above the largest respiratory organ motion (1-3 cm).
YOUNGS_MODULUS_MAX_PA = 1e9
AMPLITUDE_MAX_M = 0.05
#: tick, delay and episode-length bounds (chosen): a tick of 1 us to 0.1 s (the paper's is
#: 1 ms), a loop delay of at most 10 s, an episode of at most a day
DT_RANGE_S = (1e-6, 0.1)
DELAY_MAX_S = 10.0
DURATION_MAX_S = 86400.0
#: the fastest lateral slide of the two-pass protocol's first pass (chosen: 10x the shipped
#: 10 mm/s; palpation slides at a few mm/s to a few cm/s)
LATERAL_SPEED_MAX_M_S = 0.1
#: most patches a procedural tissue may draw
PATCHES_MAX = 1000


def _positive(path: str, value: float) -> None:
    if not (_is_number(value) and math.isfinite(value) and value > 0):
        _fail(path, value, "must be a finite number > 0")


def _non_negative(path: str, value: float) -> None:
    if not (_is_number(value) and math.isfinite(value) and value >= 0):
        _fail(path, value, "must be a finite number >= 0")


def _finite(path: str, value: float) -> None:
    if not (_is_number(value) and math.isfinite(value)):
        _fail(path, value, "must be a finite number")


def _modulus(path: str, value: float) -> None:
    _positive(path, value)
    if value > YOUNGS_MODULUS_MAX_PA:
        _fail(path, value, f"must be <= {YOUNGS_MODULUS_MAX_PA:g} Pa (no soft tissue is stiffer)")


def _amplitude(path: str, value: float) -> None:
    _non_negative(path, value)
    if value > AMPLITUDE_MAX_M:
        _fail(path, value, f"must be <= {AMPLITUDE_MAX_M:g} m (larger than any organ motion)")


def _pair(path: str, value: Any) -> None:
    if not (isinstance(value, tuple) and len(value) == 2):
        _fail(path, value, "must be a pair of numbers")
    for i, v in enumerate(value):
        _finite(f"{path}[{i}]", v)


def _range(path: str, value: Any, positive: bool = True) -> None:
    _pair(path, value)
    lo, hi = value
    if positive:
        _positive(f"{path}[0]", lo)
    if hi < lo:
        _fail(path, value, "must be (low, high) with low <= high")


# --------------------------------------------------------------------------------------------
# Tissue
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class PatchConfig:
    """A region of the surface with its own Young's modulus.

    Attributes
    ----------
    shape : {"rectangle", "ellipse", "gaussian"}
    center_m : (float, float)
        Centre (x, y) on the surface, m.
    size_m : (float, float)
        Rectangle: full width and height, m. Ellipse: full axes, m. Gaussian: standard
        deviations (sigma_x, sigma_y), m.
    youngs_modulus_pa : float
        Young's modulus inside the patch (Gaussian: at its centre), Pa.
    edge_width_m : float
        Width over which the modulus blends from outside to inside (C1 smoothstep centred on
        the nominal edge), m. 0 gives a sharp step (the paper's cube slider). Ignored for
        Gaussian blobs, which are smooth by construction.
    name : str
        Label used in figures and tables (e.g. the paper's "S5").
    """

    shape: str
    center_m: tuple[float, float]
    size_m: tuple[float, float]
    youngs_modulus_pa: float
    edge_width_m: float = 0.0
    name: str = ""

    def validate(self, path: str) -> None:
        if self.shape not in PATCH_SHAPES:
            _fail(f"{path}.shape", self.shape, f"must be one of {PATCH_SHAPES}")
        _pair(f"{path}.center_m", self.center_m)
        _pair(f"{path}.size_m", self.size_m)
        for i, s in enumerate(self.size_m):
            _positive(f"{path}.size_m[{i}]", s)
        _modulus(f"{path}.youngs_modulus_pa", self.youngs_modulus_pa)
        _non_negative(f"{path}.edge_width_m", self.edge_width_m)


@dataclass(frozen=True)
class LayerConfig:
    """An interface below the surface: below ``depth_m`` the tissue has ``youngs_modulus_pa``.

    The effective modulus felt by an indentor blends smoothly towards the deeper value as the
    indentation approaches the interface (see :mod:`softcontact_env.physics.tissue`); the paper's
    "``K_2``" underneath layer.

    Attributes
    ----------
    depth_m : float
        Depth of the interface below the undeformed surface, m.
    youngs_modulus_pa : float
        Young's modulus of the material below the interface, Pa.
    """

    depth_m: float
    youngs_modulus_pa: float

    def validate(self, path: str) -> None:
        _positive(f"{path}.depth_m", self.depth_m)
        _modulus(f"{path}.youngs_modulus_pa", self.youngs_modulus_pa)


@dataclass(frozen=True)
class NoduleConfig:
    """A buried stiff inclusion (the paper's ``K_2`` under a patch).

    Attributes
    ----------
    center_m : (float, float)
        Centre (x, y) on the surface above the nodule, m.
    radius_m : float
        In-plane radius, m.
    depth_m : float
        Depth of its top below the undeformed surface, m.
    youngs_modulus_pa : float
        Young's modulus of the nodule, Pa.
    edge_width_m : float
        In-plane blending width of its rim, m (0: sharp).
    """

    center_m: tuple[float, float]
    radius_m: float
    depth_m: float
    youngs_modulus_pa: float
    edge_width_m: float = 0.0

    def validate(self, path: str) -> None:
        _pair(f"{path}.center_m", self.center_m)
        _positive(f"{path}.radius_m", self.radius_m)
        _positive(f"{path}.depth_m", self.depth_m)
        _modulus(f"{path}.youngs_modulus_pa", self.youngs_modulus_pa)
        _non_negative(f"{path}.edge_width_m", self.edge_width_m)


@dataclass(frozen=True)
class TissueConfig:
    """The soft surface: a Young's-modulus field, its layers, and its contact law.

    Attributes
    ----------
    background_youngs_modulus_pa : float
        Modulus outside every patch, Pa. Default 60 kPa (chosen: soft silicone, Ecoflex-like).
    poisson_ratio : float
        In (0, 0.5]. Default 0.5 (paper: "for silicone material nu ~ 0.5").
    contact_law : {"linear", "hertz", "hunt_crossley"}
        ``linear``: ``F = K d + D d'`` with ``K = 2 a E / (1 - nu^2)`` (Sneddon's flat punch of
        radius ``a``; the model the estimator assumes). ``hertz``: ``F = 4 sqrt(a) E d^1.5 /
        (3 (1 - nu^2))`` (paper eq. hertz_model). ``hunt_crossley``: Hertz times
        ``(1 + 1.5 alpha d')``.
    damping_time_constant_s : float
        Linear law: ``D = tau K``, s. Default 2 ms (chosen).
    hunt_crossley_alpha_s_per_m : float
        Hunt–Crossley damping coefficient alpha, s/m. Default 0.3 s/m (chosen; soft tissue
        values in the literature are 0.1–1 s/m).
    friction_coefficient : float
        Coulomb coefficient ``mu`` of the tool face and the probe tip sliding on the surface
        (dimensionless, >= 0): a tangential force ``mu F_n`` against the lateral velocity,
        applied on the PyBullet arm only (the reduced backend is 1-DOF along the normal).
        Default 0 (frictionless, as the analytic contact laws assume; no value was measured
        for the paper's silicone phantom, so none is picked for silicone).
    patches, layers, nodules
        Painted in order (a later patch overrides an earlier one where they overlap); layers
        sorted by strictly increasing depth.
    """

    background_youngs_modulus_pa: float = 60e3
    poisson_ratio: float = 0.5
    contact_law: str = "linear"
    damping_time_constant_s: float = 0.002
    hunt_crossley_alpha_s_per_m: float = 0.3
    friction_coefficient: float = 0.0
    patches: tuple[PatchConfig, ...] = ()
    layers: tuple[LayerConfig, ...] = ()
    nodules: tuple[NoduleConfig, ...] = ()

    def validate(self, path: str) -> None:
        _modulus(f"{path}.background_youngs_modulus_pa", self.background_youngs_modulus_pa)
        nu = self.poisson_ratio
        if not (_is_number(nu) and 0.0 < nu <= 0.5):
            _fail(f"{path}.poisson_ratio", nu, "must lie in (0, 0.5]")
        if self.contact_law not in CONTACT_LAWS:
            _fail(f"{path}.contact_law", self.contact_law, f"must be one of {CONTACT_LAWS}")
        _non_negative(f"{path}.damping_time_constant_s", self.damping_time_constant_s)
        _non_negative(f"{path}.hunt_crossley_alpha_s_per_m", self.hunt_crossley_alpha_s_per_m)
        _non_negative(f"{path}.friction_coefficient", self.friction_coefficient)
        for i, p in enumerate(self.patches):
            p.validate(f"{path}.patches[{i}]")
        for i, layer in enumerate(self.layers):
            layer.validate(f"{path}.layers[{i}]")
            if i and layer.depth_m <= self.layers[i - 1].depth_m:
                _fail(
                    f"{path}.layers[{i}].depth_m",
                    layer.depth_m,
                    f"layers must be listed by strictly increasing depth; layers[{i - 1}] is "
                    f"at {self.layers[i - 1].depth_m} m, so these layers overlap",
                )
        for i, n in enumerate(self.nodules):
            n.validate(f"{path}.nodules[{i}]")
            if self.layers and n.depth_m >= self.layers[0].depth_m:
                _fail(
                    f"{path}.nodules[{i}].depth_m",
                    n.depth_m,
                    "a nodule must be buried in the top layer, above the first layer "
                    f"interface at {self.layers[0].depth_m} m",
                )


# --------------------------------------------------------------------------------------------
# Motion, probe, tool, sensor, filters, robot
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class MotionConfig:
    """Motion of the surface along its average normal, ``z_s(t)``.

    Attributes
    ----------
    kind : {"static", "sinusoid", "physiological"}
    amplitude_m : float
        Sinusoid amplitude, m. Default 1 mm (chosen: small enough that the paper's fixed-gain
        controller stays safe; see ``docs/physics.md``, "What the loop can do").
    frequency_hz : float
        Sinusoid frequency, Hz. Default 0.5 Hz (paper, pulsating membrane).
    cardiac_amplitude_m, cardiac_rate_hz : float
        Heartbeat: fundamental amplitude (m) and rate (Hz; 1–1.3 Hz is 60–78 bpm).
    cardiac_harmonics : tuple of float
        Relative amplitudes of harmonics 2, 3, ... of the heartbeat.
    respiration_amplitude_m, respiration_rate_hz : float
        Breathing: amplitude (m) and rate (Hz; 0.2–0.3 Hz is 12–18 breaths/min).
    rate_jitter, amplitude_jitter : float
        At every reset each rate and amplitude is multiplied by ``1 + U(-j, j)`` drawn from
        the environment's generator, and the phases are drawn uniformly. 0 (default) keeps
        the motion deterministic with zero phase. Must be < 1.
    mode_shape : {"uniform", "membrane"}
        Spatial shape of the motion. ``uniform`` (default): the whole surface moves as a rigid
        plate, ``z_s(x, y, t) = z_s(t)``. ``membrane``: the first mode of a clamped membrane,
        ``z_s(x, y, t) = phi(x, y) z_s(t)`` with ``phi = 1`` at the membrane's centre and 0
        on and beyond its rim, so the amplitudes above are those at the centre.
    membrane_shape : {"rectangle", "circle"}
        ``rectangle``: ``phi = cos(pi dx / L_x) cos(pi dy / L_y)``; ``circle``:
        ``phi = J0(j_01 rho / R_m)`` with ``j_01 = 2.4048`` (first zero of the Bessel function
        J0) and ``R_m = membrane_size_m[0] / 2``.
    membrane_center_m, membrane_size_m : (float, float)
        Centre (x, y) and extent ``(L_x, L_y)`` of the clamped membrane, m (circle: diameter
        ``L_x``). Default centre (0.042, 0) and extent (0.1, 0.06) m (chosen: the shipped
        paths run from x = 0.004 to 0.08 m, where ``phi`` is about 0.37).
    wave_speed_m_s : float
        0 (default): a standing mode. > 0: the oscillation travels along +x at this speed,
        m/s, ``z_s = phi(x, y) sum A sin(w (t - (x - x_c) / c) + phi_0)``.

    Beat-to-beat variability of the ``physiological`` motion (all off by default; the other
    kinds ignore them). Each beat keeps the harmonic shape, time-warped to its own interval,
    and is drawn at every reset (``softcontact_env.physics.heartbeat``; ``docs/physics.md``,
    "Beat-to-beat motion"):

    rr_sd_fraction : float
        Standard deviation of the RR interval over its mean (dimensionless, < 0.2). Healthy
        adults at rest: 0.03-0.06 over a few minutes (SDNN about 30-50 ms at RR 0.8-1 s;
        Task Force of the ESC and NASPE, Circulation 93:1043, 1996).
    rr_lf_hf_ratio : float
        Ratio of the RR variance's low-frequency (Mayer wave) part to its high-frequency part,
        the respiratory sinus arrhythmia, locked to the breathing. Default 0.5 (ECGSYN,
        McSharry et al., IEEE TBME 50:289, 2003).
    rr_lf_hz, rr_lf_width_hz : float
        Centre and width (standard deviation) of the LF spectral peak, Hz. Default 0.1 and
        0.01 Hz (ECGSYN).
    ectopic_rate_per_min : float
        Premature beats per minute (< 30). Each shortens its interval by
        ``ectopic_prematurity`` and lengthens the next by the same time (a full compensatory
        pause).
    ectopic_prematurity : float
        The premature interval's shortening as a fraction of the RR interval, in [0, 0.8).
        Default 0.35 (chosen: a coupling interval of 65 % of the cycle, within the 50-80 % of
        ventricular premature beats).
    respiration_interval_sd_fraction, respiration_depth_sd_fraction : float
        Breath-to-breath coefficients of variation of the breath's duration and depth (< 0.3
        each). Resting adults: of the order of 0.1-0.3 (Tobin et al., Chest 84:202, 1983).
    """

    kind: str = "static"
    amplitude_m: float = 1e-3
    frequency_hz: float = 0.5
    cardiac_amplitude_m: float = 1e-3
    cardiac_rate_hz: float = 1.2
    cardiac_harmonics: tuple[float, ...] = (0.4, 0.15)
    respiration_amplitude_m: float = 1.5e-3
    respiration_rate_hz: float = 0.25
    rate_jitter: float = 0.0
    amplitude_jitter: float = 0.0
    mode_shape: str = "uniform"
    membrane_shape: str = "rectangle"
    membrane_center_m: tuple[float, float] = (0.042, 0.0)
    membrane_size_m: tuple[float, float] = (0.1, 0.06)
    wave_speed_m_s: float = 0.0
    rr_sd_fraction: float = 0.0
    rr_lf_hf_ratio: float = 0.5
    rr_lf_hz: float = 0.1
    rr_lf_width_hz: float = 0.01
    ectopic_rate_per_min: float = 0.0
    ectopic_prematurity: float = 0.35
    respiration_interval_sd_fraction: float = 0.0
    respiration_depth_sd_fraction: float = 0.0

    @property
    def beat_to_beat(self) -> bool:
        """Whether the motion varies from beat to beat (a physiological motion with any of
        the RR, ectopic or breath-to-breath options set)."""
        return self.kind == "physiological" and bool(
            self.rr_sd_fraction
            or self.ectopic_rate_per_min
            or self.respiration_interval_sd_fraction
            or self.respiration_depth_sd_fraction
        )

    def max_frequency_hz(self) -> float:
        """Highest frequency present in the motion (with jitter), Hz."""
        if self.kind == "sinusoid":
            return self.frequency_hz * (1 + self.rate_jitter)
        if self.kind == "physiological":
            n = 1 + len(self.cardiac_harmonics)
            cardiac, breath = n * self.cardiac_rate_hz, self.respiration_rate_hz
            if self.beat_to_beat:
                # the shortest RR (1 - 4 sd) (1 - q) and breath 1 - 3 sd of the heartbeat module
                cardiac /= (1 - 4 * self.rr_sd_fraction) * (
                    1 - (self.ectopic_prematurity if self.ectopic_rate_per_min else 0.0)
                )
                breath /= 1 - 3 * self.respiration_interval_sd_fraction
            return max(cardiac, breath) * (1 + self.rate_jitter)
        return 0.0

    def max_amplitude_m(self) -> float:
        """Largest possible excursion |z_s| from the rest height, m."""
        j = 1 + self.amplitude_jitter
        if self.kind == "sinusoid":
            return self.amplitude_m * j
        if self.kind == "physiological":
            cardiac = self.cardiac_amplitude_m * (1 + sum(abs(h) for h in self.cardiac_harmonics))
            # the deepest breath: 1 + 3 sd (the heartbeat module's clip)
            depth = 1 + 3 * self.respiration_depth_sd_fraction if self.beat_to_beat else 1.0
            return (cardiac + self.respiration_amplitude_m * depth) * j
        return 0.0

    def validate(self, path: str) -> None:
        if self.kind not in MOTION_KINDS:
            _fail(f"{path}.kind", self.kind, f"must be one of {MOTION_KINDS}")
        for name in ("amplitude_m", "cardiac_amplitude_m", "respiration_amplitude_m"):
            _amplitude(f"{path}.{name}", getattr(self, name))
        for name in ("frequency_hz", "cardiac_rate_hz", "respiration_rate_hz"):
            _non_negative(f"{path}.{name}", getattr(self, name))
        for i, h in enumerate(self.cardiac_harmonics):
            _non_negative(f"{path}.cardiac_harmonics[{i}]", h)
        if self.max_amplitude_m() > AMPLITUDE_MAX_M:
            _fail(
                f"{path}.kind",
                self.kind,
                f"the motion's largest excursion {self.max_amplitude_m():g} m exceeds "
                f"{AMPLITUDE_MAX_M:g} m",
            )
        for name in ("rate_jitter", "amplitude_jitter"):
            v = getattr(self, name)
            _non_negative(f"{path}.{name}", v)
            if v >= 1:
                _fail(f"{path}.{name}", v, "must be < 1")
        if self.mode_shape not in MODE_SHAPES:
            _fail(f"{path}.mode_shape", self.mode_shape, f"must be one of {MODE_SHAPES}")
        if self.membrane_shape not in MEMBRANE_SHAPES:
            _fail(
                f"{path}.membrane_shape", self.membrane_shape, f"must be one of {MEMBRANE_SHAPES}"
            )
        _pair(f"{path}.membrane_center_m", self.membrane_center_m)
        _pair(f"{path}.membrane_size_m", self.membrane_size_m)
        for i, v in enumerate(self.membrane_size_m):
            _positive(f"{path}.membrane_size_m[{i}]", v)
        _non_negative(f"{path}.wave_speed_m_s", self.wave_speed_m_s)
        # beat-to-beat bounds (chosen): beyond them the clipped draws of the heartbeat module
        # would reach zero or negative intervals
        for name, hi in (
            ("rr_sd_fraction", 0.2),
            ("ectopic_rate_per_min", 30.0),
            ("ectopic_prematurity", 0.8),
            ("respiration_interval_sd_fraction", 0.3),
            ("respiration_depth_sd_fraction", 0.3),
        ):
            v = getattr(self, name)
            _non_negative(f"{path}.{name}", v)
            if v >= hi:
                _fail(f"{path}.{name}", v, f"must be < {hi:g}")
        _non_negative(f"{path}.rr_lf_hf_ratio", self.rr_lf_hf_ratio)
        _positive(f"{path}.rr_lf_hz", self.rr_lf_hz)
        _positive(f"{path}.rr_lf_width_hz", self.rr_lf_width_hz)
        if self.beat_to_beat and (self.cardiac_rate_hz <= 0 or self.respiration_rate_hz <= 0):
            _fail(
                f"{path}.cardiac_rate_hz",
                self.cardiac_rate_hz,
                "and respiration_rate_hz must be > 0 for beat-to-beat variability",
            )


@dataclass(frozen=True)
class ProbeConfig:
    """The stiffness probe: a tip of radius ``r`` protruding from the tool, driven sinusoidally.

    Attributes
    ----------
    radius_m : float
        Effective contact radius ``r`` of the tip, m. Default 2 mm (chosen; paper: ``r < R``).
    frequency_hz : float
        Excitation frequency, Hz. Default 20 Hz (paper).
    amplitude_m : float
        Excitation amplitude, m. Default 0.05 mm (paper). 0 switches the excitation off.
    protrusion_m : float
        Mean protrusion of the tip beyond the tool face, m. Default 0.3 mm (chosen: keeps the
        tip in contact whenever the tool is).
    encoder_resolution_m : float
        Quantisation of the measured shaft displacement, m. Default 0 (ideal encoder).
    mass_kg : float
        Moving mass of the probe shaft and tip, kg. Default 1 g (chosen: the paper's probe is
        "low-inertia"). The wrist sensor feels ``m p''`` on top of the contact force, so at
        20 Hz the probe's apparent stiffness is lower by ``m (2 pi f)^2`` (16 N/m for 1 g):
        the estimator's ``F = K d + D d'`` has no mass term.
    """

    radius_m: float = 2e-3
    frequency_hz: float = 20.0
    amplitude_m: float = 5e-5
    protrusion_m: float = 3e-4
    encoder_resolution_m: float = 0.0
    mass_kg: float = 1e-3

    def validate(self, path: str) -> None:
        _positive(f"{path}.radius_m", self.radius_m)
        _positive(f"{path}.mass_kg", self.mass_kg)
        _positive(f"{path}.frequency_hz", self.frequency_hz)
        _amplitude(f"{path}.amplitude_m", self.amplitude_m)
        _non_negative(f"{path}.protrusion_m", self.protrusion_m)
        _non_negative(f"{path}.encoder_resolution_m", self.encoder_resolution_m)
        if self.amplitude_m > self.protrusion_m:
            _fail(
                f"{path}.amplitude_m",
                self.amplitude_m,
                f"must not exceed protrusion_m={self.protrusion_m} (the tip would retract "
                "behind the tool face)",
            )


@dataclass(frozen=True)
class ToolConfig:
    """The tool (indentor) that carries the probe.

    Attributes
    ----------
    radius_m : float
        Effective contact radius ``R``, m. Default 6 mm (chosen). The paper scales the probe
        stiffness to the tool by ``c = R / r``.
    """

    radius_m: float = 6e-3

    def validate(self, path: str) -> None:
        _positive(f"{path}.radius_m", self.radius_m)


@dataclass(frozen=True)
class ImagingConfig:
    """An imaging channel (``sensor.imaging``): the surface's height under the tool, measured
    in frames, as an ultrasound tracker of the tissue's motion gives it.

    Frame ``k`` is taken at ``k / rate_hz`` (the imager runs before the episode starts too) and
    reaches the policy ``latency_s`` later; between frames the last one is held. Its value is
    the surface motion ``z_s`` (m, relative to the rest height, the motion's spatial shape
    included) at the tool's lateral position at the frame's time, plus white Gaussian noise.
    Defaults from the 3-D ultrasound servoing of Yuen et al. (IEEE T-RO 26:888, 2010; Kesner
    & Howe, IJRR 30:1214, 2011): 28 Hz volumes, about 0.1 s of acquisition and tracking
    delay, tracking noise of the order of 0.2 mm.

    Attributes
    ----------
    rate_hz : float
        Frame rate, Hz. Default 28 Hz (chosen within the cited 25-30 Hz).
    latency_s : float
        From a frame's acquisition to its arrival, s. Default 0.1 s (within 0.05-0.15 s).
    noise_std_m : float
        Standard deviation of each frame's height error, m. Default 0.2 mm (within 0.1-0.3 mm).
    """

    rate_hz: float = 28.0
    latency_s: float = 0.1
    noise_std_m: float = 0.2e-3

    def validate(self, path: str) -> None:
        _positive(f"{path}.rate_hz", self.rate_hz)
        if self.rate_hz > 1e4:
            _fail(f"{path}.rate_hz", self.rate_hz, "must be <= 1e4 Hz")
        _non_negative(f"{path}.latency_s", self.latency_s)
        if self.latency_s > DELAY_MAX_S:
            _fail(f"{path}.latency_s", self.latency_s, f"must be <= {DELAY_MAX_S:g} s")
        _non_negative(f"{path}.noise_std_m", self.noise_std_m)
        if self.noise_std_m > AMPLITUDE_MAX_M:
            _fail(f"{path}.noise_std_m", self.noise_std_m, f"must be <= {AMPLITUDE_MAX_M:g} m")


@dataclass(frozen=True)
class EcgConfig:
    """An ECG channel (``sensor.ecg``): R-peak events of the heartbeat that moves the surface.

    The R peaks are the times at which the heartbeat's phase starts a beat (the fundamental's
    phase is a multiple of ``2 pi``; with beat-to-beat variability, the beat schedule's knots).
    A sinusoidal motion's cycles count as beats; a static surface has none. A peak is known
    ``detection_delay_s`` after it happens, its time read with a Gaussian error of
    ``timing_noise_s``. The channel reports the time since the last known peak and the last
    known RR interval (s).

    Attributes
    ----------
    detection_delay_s : float
        Delay of the R-peak detector, s. Default 0.05 s (chosen: of the order of the
        filters of the Pan-Tompkins detector, IEEE TBME 32:230, 1985; a real-time detector
        reports a peak tens of ms after it).
    timing_noise_s : float
        Standard deviation of a detected peak's time, s. Default 2 ms (chosen: a few samples
        at the usual 250-500 Hz ECG rates).
    """

    detection_delay_s: float = 0.05
    timing_noise_s: float = 0.002

    def validate(self, path: str) -> None:
        _non_negative(f"{path}.detection_delay_s", self.detection_delay_s)
        if self.detection_delay_s > DELAY_MAX_S:
            _fail(
                f"{path}.detection_delay_s",
                self.detection_delay_s,
                f"must be <= {DELAY_MAX_S:g} s",
            )
        _non_negative(f"{path}.timing_noise_s", self.timing_noise_s)
        if self.timing_noise_s > 0.1:
            _fail(f"{path}.timing_noise_s", self.timing_noise_s, "must be <= 0.1 s")


@dataclass(frozen=True)
class SensorConfig:
    """Wrist force/torque sensor (ATI Mini45-like), normal axis.

    Attributes
    ----------
    bias_n : float
        Offset left after taring, N. Default 0.
    noise_std_n : float
        Standard deviation of white Gaussian noise, N. Default 0.01 N (chosen; of the order of
        a Mini45 on a 16-bit DAQ).
    resolution_n : float
        Quantisation step, N. Default 1/320 N (chosen; ATI lists 1/16 N for the Net F/T with
        the SI-145-5 calibration, which would bury the probe's 0.02–0.1 N response in
        quantisation: set 0.0625 to see that). 0 disables quantisation.
    saturation_n : float
        Measurement range, +/- N. Default 290 N (Mini45 SI-145-5, Fz). 0 disables saturation.
    imaging : ImagingConfig or None
        An imaging channel of the surface's motion (None, the default: no imaging). Its
        readings extend the observation (``imaging_height``, ``imaging_age``).
    ecg : EcgConfig or None
        An ECG channel of R-peak events (None, the default). Its readings extend the
        observation (``ecg_since_r``, ``ecg_rr``).
    """

    bias_n: float = 0.0
    noise_std_n: float = 0.01
    resolution_n: float = 1.0 / 320.0
    saturation_n: float = 290.0
    imaging: ImagingConfig | None = None
    ecg: EcgConfig | None = None

    def validate(self, path: str) -> None:
        if self.imaging is not None:
            self.imaging.validate(f"{path}.imaging")
        if self.ecg is not None:
            self.ecg.validate(f"{path}.ecg")
        _finite(f"{path}.bias_n", self.bias_n)
        _non_negative(f"{path}.noise_std_n", self.noise_std_n)
        _non_negative(f"{path}.resolution_n", self.resolution_n)
        _non_negative(f"{path}.saturation_n", self.saturation_n)


@dataclass(frozen=True)
class FilterConfig:
    """FIR filters (``scipy.signal.firwin``, Hamming window) for the two channels.

    Attributes
    ----------
    probe_band_hz : (float, float)
        Probe channel band-pass, Hz. Default 8–18 Hz (paper). The 20 Hz excitation lies just
        outside this band; the same filter is applied to displacement and force so their
        ratio is unbiased. ``(12, 28)`` centres the band on the excitation.
    probe_numtaps : int
        Taps of the band-pass (odd). Default 201 (group delay 100 ms at 1 kHz). With 201
        Hamming taps the transition bands are about +/-8 Hz wide: the gain is within 1 dB of
        0 dB only over 10.7–15.3 Hz, -4.5 dB at the nominal 8 and 18 Hz edges, -9 dB at the
        20 Hz excitation, -53 dB at the 0.5 Hz pulsation, and DC is nulled exactly
        (:func:`softcontact_env.physics.filters.bandpass_taps`). More taps sharpen the band at the
        cost of delay; see tests/physics/test_filters_sensor.py.
    control_cutoff_hz : float
        Control channel low-pass cut-off, Hz. Default 8 Hz (paper).
    control_numtaps : int
        Taps of the low-pass (odd). Default 101 (group delay 50 ms at 1 kHz).
    """

    probe_band_hz: tuple[float, float] = (8.0, 18.0)
    probe_numtaps: int = 201
    control_cutoff_hz: float = 8.0
    control_numtaps: int = 101

    def validate(self, path: str) -> None:
        _range(f"{path}.probe_band_hz", self.probe_band_hz)
        if self.probe_band_hz[0] == self.probe_band_hz[1]:
            _fail(f"{path}.probe_band_hz", self.probe_band_hz, "band must have low < high")
        _positive(f"{path}.control_cutoff_hz", self.control_cutoff_hz)
        for name in ("probe_numtaps", "control_numtaps"):
            n = getattr(self, name)
            if not (isinstance(n, int) and n >= 3 and n % 2 == 1):
                _fail(f"{path}.{name}", n, "must be an odd integer >= 3")


@dataclass(frozen=True)
class RobotConfig:
    """The robot along the surface normal and the loop's lumped delay.

    Attributes
    ----------
    natural_frequency_rad_s : float
        Closed-loop position bandwidth of the arm, rad/s. Default 300 (paper, Fig. 3).
    damping_ratio : float
        Default 0.9 (paper, Fig. 3).
    total_delay_s : float
        Lumped loop delay ``T_d`` (joint friction + low-pass FIR), s. Default 0.1 s (paper).
        The control filter's own group delay is part of it; the rest is an explicit command
        latency, which must not be negative.
    max_speed_m_s : float
        Limit on the commanded normal speed, m/s. Default 20 mm/s (chosen; a safety limit on
        the approach).
    """

    natural_frequency_rad_s: float = 300.0
    damping_ratio: float = 0.9
    total_delay_s: float = 0.1
    max_speed_m_s: float = 0.02

    def validate(self, path: str) -> None:
        _positive(f"{path}.natural_frequency_rad_s", self.natural_frequency_rad_s)
        _positive(f"{path}.damping_ratio", self.damping_ratio)
        _non_negative(f"{path}.total_delay_s", self.total_delay_s)
        if self.total_delay_s > DELAY_MAX_S:
            _fail(f"{path}.total_delay_s", self.total_delay_s, f"must be <= {DELAY_MAX_S:g} s")
        _positive(f"{path}.max_speed_m_s", self.max_speed_m_s)


@dataclass(frozen=True)
class TaskConfig:
    """The force-tracking task.

    Attributes
    ----------
    dt_s : float
        Physics and control tick, s. Default 1 ms (KUKA FRI at 1 kHz; paper).
    decision_ticks : int
        Ticks per agent decision. Default 20 (50 Hz).
    duration_s : float
        Episode length (truncation), s.
    force_desired_n : float
        Desired normal force ``F_d``, N. Default 5 N (paper).
    force_max_n : float
        Safety limit on the true force, N; exceeding it terminates as unsafe. Default 15 N.
    contact_loss_timeout_s : float
        Contact lost for longer than this after first contact is unsafe, s. Default 0.25 s.
    start_height_m : float
        Initial gap between the tool face and the highest the surface can reach, m.
    path_start_m, path_end_m : (float, float)
        Straight sliding path (x, y) across the surface, m.
    slide_speed_m_s : float
        Speed along the path once contact is made, m/s. Default 10 mm/s (chosen).
    slide_delay_s : float
        Time held still after first contact before sliding, s.
    stiffness_range_n_per_m : (float, float)
        Range of the probe stiffness estimate ``K_hat`` that the action maps to (log-uniform),
        N/m.
    gain_multiplier_range : (float, float)
        Range of the multipliers of the nominal ``K_P`` and ``K_I`` (log-uniform).
    kp_nominal, ki_nominal : float
        Nominal PI gains: ``K_P`` (dimensionless) and ``K_I`` (1/s), tuned for ``C K = 1``.
    ff_velocity_limit_m_s : float
        Range +/- of the optional feed-forward normal velocity action, m/s.
    overshoot_tolerance_n : float
        Force above ``F_d`` by more than this is penalised, N.
    weight_overshoot, weight_action_rate, weight_unsafe : float
        Reward weights (dimensionless).
    passes : int
        How many times the tool runs the path: 1 (default: every shipped table) or 2 (the
        two-pass protocol, palpate then track). With 2, pass 1 slides from the path's start
        to its end at ``first_pass_speed_m_s``, then back to the start at
        ``return_speed_m_s``, unscored (its reward is 0 but for the approach ticks before
        first contact and the unsafe term: the safety limits hold in both passes); pass 2
        starts on the next decision boundary, holds ``slide_delay_s`` and slides at
        ``slide_speed_m_s``, and is scored like a single-pass episode whose first contact is
        pass 2's start, for ``duration_s``. Only the batched loop (``step_path="reference"``)
        runs it. See ``docs/two_pass.md``.
    first_pass_speed_m_s : float or None
        Pass 1's slide speed, m/s (None: ``slide_speed_m_s``). A slower first pass gives a
        finer stiffness map (the lock-in estimator's window covers less of the path).
    return_speed_m_s : float
        Speed of the slide back to the path's start after pass 1, m/s. Default 10 mm/s
        (chosen: the shipped slide's speed; the way back palpates too, and meets each edge
        from its other side: ``mapped_ff`` on static_cubes seeds 0-2 tracked pass 2 with
        0.43 N against 0.53 N after a 20 mm/s return). Lateral speeds are at most
        ``LATERAL_SPEED_MAX_M_S``.
    """

    dt_s: float = 1e-3
    decision_ticks: int = 20
    duration_s: float = 10.0
    force_desired_n: float = 5.0
    force_max_n: float = 15.0
    contact_loss_timeout_s: float = 0.25
    start_height_m: float = 1e-3
    path_start_m: tuple[float, float] = (0.0, 0.0)
    path_end_m: tuple[float, float] = (0.08, 0.0)
    slide_speed_m_s: float = 0.01
    slide_delay_s: float = 1.0
    stiffness_range_n_per_m: tuple[float, float] = (50.0, 5000.0)
    gain_multiplier_range: tuple[float, float] = (0.25, 4.0)
    kp_nominal: float = 0.1
    ki_nominal: float = 2.5
    ff_velocity_limit_m_s: float = 0.02
    overshoot_tolerance_n: float = 0.5
    weight_overshoot: float = 1.0
    weight_action_rate: float = 0.01
    weight_unsafe: float = 10.0
    passes: int = 1
    first_pass_speed_m_s: float | None = None
    return_speed_m_s: float = 0.01

    @property
    def step_dt_s(self) -> float:
        """Time between agent decisions, s."""
        return self.dt_s * self.decision_ticks

    @property
    def path_length_m(self) -> float:
        """Length of the straight path, m."""
        dx = self.path_end_m[0] - self.path_start_m[0]
        dy = self.path_end_m[1] - self.path_start_m[1]
        return float(math.hypot(dx, dy))

    @property
    def first_pass_speed(self) -> float:
        """Pass 1's slide speed, m/s (``first_pass_speed_m_s``, else ``slide_speed_m_s``)."""
        v = self.first_pass_speed_m_s
        return self.slide_speed_m_s if v is None else float(v)

    @property
    def first_pass_s(self) -> float:
        """Pass 1's length after the slide starts (to the end of the path and back), s; 0
        for a single pass."""
        if self.passes == 1:
            return 0.0
        length = self.path_length_m
        return length / self.first_pass_speed + length / self.return_speed_m_s

    @property
    def second_pass_hold_s(self) -> float:
        """How long pass 2 holds at the path's start before it slides, s: ``slide_delay_s``
        rounded up to a decision boundary (the backend's path law and ``mapped_ff``'s plan)."""
        h = self.step_dt_s
        return math.ceil(self.slide_delay_s / h - 1e-9) * h

    @property
    def episode_s(self) -> float:
        """The longest an episode runs, s: ``duration_s`` for one pass; for two, a contact
        just before ``duration_s`` (else the episode ends there, never touched), pass 1
        (``slide_delay_s`` + :attr:`first_pass_s`) and pass 2 (``duration_s``), each start
        rounded up to a decision boundary."""
        if self.passes == 1:
            return self.duration_s
        return 2.0 * self.duration_s + self.slide_delay_s + self.first_pass_s + 3 * self.step_dt_s

    @property
    def max_episode_steps(self) -> int:
        """The most decisions an episode has (:attr:`episode_s`; a two-pass episode ends
        ``duration_s`` after its pass 2 starts, which is sooner)."""
        return int(round(self.episode_s / self.step_dt_s))

    def validate(self, path: str) -> None:
        _positive(f"{path}.dt_s", self.dt_s)
        if not DT_RANGE_S[0] <= self.dt_s <= DT_RANGE_S[1]:
            _fail(
                f"{path}.dt_s", self.dt_s, f"must lie in [{DT_RANGE_S[0]:g}, {DT_RANGE_S[1]:g}] s"
            )
        if not (isinstance(self.decision_ticks, int) and self.decision_ticks >= 1):
            _fail(f"{path}.decision_ticks", self.decision_ticks, "must be an integer >= 1")
        _positive(f"{path}.duration_s", self.duration_s)
        if self.duration_s > DURATION_MAX_S:
            _fail(f"{path}.duration_s", self.duration_s, f"must be <= {DURATION_MAX_S:g} s")
        if self.duration_s < self.step_dt_s:
            _fail(f"{path}.duration_s", self.duration_s, "must cover at least one decision")
        _positive(f"{path}.force_desired_n", self.force_desired_n)
        _positive(f"{path}.force_max_n", self.force_max_n)
        if self.force_max_n <= self.force_desired_n:
            _fail(f"{path}.force_max_n", self.force_max_n, "must exceed force_desired_n")
        _positive(f"{path}.contact_loss_timeout_s", self.contact_loss_timeout_s)
        _non_negative(f"{path}.start_height_m", self.start_height_m)
        _pair(f"{path}.path_start_m", self.path_start_m)
        _pair(f"{path}.path_end_m", self.path_end_m)
        _non_negative(f"{path}.slide_speed_m_s", self.slide_speed_m_s)
        _non_negative(f"{path}.slide_delay_s", self.slide_delay_s)
        _range(f"{path}.stiffness_range_n_per_m", self.stiffness_range_n_per_m)
        _range(f"{path}.gain_multiplier_range", self.gain_multiplier_range)
        _non_negative(f"{path}.kp_nominal", self.kp_nominal)
        _positive(f"{path}.ki_nominal", self.ki_nominal)
        _non_negative(f"{path}.ff_velocity_limit_m_s", self.ff_velocity_limit_m_s)
        _non_negative(f"{path}.overshoot_tolerance_n", self.overshoot_tolerance_n)
        for name in ("weight_overshoot", "weight_action_rate", "weight_unsafe"):
            _non_negative(f"{path}.{name}", getattr(self, name))
        if not (isinstance(self.passes, int) and not isinstance(self.passes, bool)) or (
            self.passes not in (1, 2)
        ):
            _fail(f"{path}.passes", self.passes, "must be 1 or 2")
        # pass 1's speeds: moving, and within the lateral speeds the contact model covers
        for name in ("first_pass_speed_m_s", "return_speed_m_s"):
            value = getattr(self, name)
            if value is None and name == "first_pass_speed_m_s":
                continue
            _positive(f"{path}.{name}", value)
            if value > LATERAL_SPEED_MAX_M_S:
                _fail(f"{path}.{name}", value, f"must be <= {LATERAL_SPEED_MAX_M_S:g} m/s")
        if self.passes == 2:
            name = (
                "first_pass_speed_m_s"
                if self.first_pass_speed_m_s is not None
                else "slide_speed_m_s"
            )
            _positive(f"{path}.{name}", self.first_pass_speed)
            if self.path_length_m <= 0.0:
                _fail(f"{path}.path_end_m", self.path_end_m, "must differ from path_start_m")
        if self.episode_s > DURATION_MAX_S:
            _fail(
                f"{path}.duration_s", self.duration_s, f"two passes must fit {DURATION_MAX_S:g} s"
            )


@dataclass(frozen=True)
class RandomTissueConfig:
    """Procedural tissue drawn from the environment's generator at every reset.

    Attributes
    ----------
    num_patches : (int, int)
        Inclusive range of the number of patches.
    youngs_modulus_range_pa : (float, float)
        Log-uniform range of the background modulus, Pa (patches are clipped to it).
    patch_ratio_max : float
        A patch's modulus is the background's times a log-uniform factor in
        ``[1/ratio, ratio]``. Default 2: crossing a patch edge faster than the loop can react
        multiplies the force by up to that ratio, and ``F_d x ratio`` must stay below
        ``F_max`` for the episode to be feasible at all.
    patch_size_range_m : (float, float)
        Uniform range of patch sizes, m.
    edge_width_range_m : (float, float)
        Uniform range of patch edge widths, m.
    layer_probability, nodule_probability : float
        Chance of a stiffer substrate layer and of one buried nodule.
    motion_kinds : tuple of str
        Motion kinds drawn uniformly.
    train_seeds, test_seeds : (int, int)
        Half-open seed ranges ``[start, stop)``: train on the first, report on the second.
    """

    num_patches: tuple[int, int] = (2, 6)
    youngs_modulus_range_pa: tuple[float, float] = (20e3, 250e3)
    patch_ratio_max: float = 2.0
    patch_size_range_m: tuple[float, float] = (0.008, 0.03)
    edge_width_range_m: tuple[float, float] = (0.001, 0.006)
    layer_probability: float = 0.3
    nodule_probability: float = 0.3
    motion_kinds: tuple[str, ...] = ("static", "sinusoid", "physiological")
    train_seeds: tuple[int, int] = (0, 10_000)
    test_seeds: tuple[int, int] = (1_000_000, 1_000_100)

    def validate(self, path: str) -> None:
        lo, hi = self.num_patches
        if not (isinstance(lo, int) and isinstance(hi, int) and 0 <= lo <= hi <= PATCHES_MAX):
            _fail(
                f"{path}.num_patches",
                self.num_patches,
                f"must be integers 0 <= low <= high <= {PATCHES_MAX}",
            )
        _range(f"{path}.youngs_modulus_range_pa", self.youngs_modulus_range_pa)
        _modulus(f"{path}.youngs_modulus_range_pa[1]", self.youngs_modulus_range_pa[1])
        _positive(f"{path}.patch_ratio_max", self.patch_ratio_max)
        if self.patch_ratio_max < 1:
            _fail(f"{path}.patch_ratio_max", self.patch_ratio_max, "must be >= 1")
        _range(f"{path}.patch_size_range_m", self.patch_size_range_m)
        _range(f"{path}.edge_width_range_m", self.edge_width_range_m, positive=False)
        _non_negative(f"{path}.edge_width_range_m[0]", self.edge_width_range_m[0])
        for name in ("layer_probability", "nodule_probability"):
            v = getattr(self, name)
            if not (_is_number(v) and 0 <= v <= 1):
                _fail(f"{path}.{name}", v, "must lie in [0, 1]")
        for i, k in enumerate(self.motion_kinds):
            if k not in MOTION_KINDS:
                _fail(f"{path}.motion_kinds[{i}]", k, f"must be one of {MOTION_KINDS}")
        for name in ("train_seeds", "test_seeds"):
            a, b = getattr(self, name)
            if not (isinstance(a, int) and isinstance(b, int) and 0 <= a < b):
                _fail(f"{path}.{name}", (a, b), "must be integers 0 <= start < stop")
        (a0, a1), (b0, b1) = self.train_seeds, self.test_seeds
        if a0 < b1 and b0 < a1:
            _fail(f"{path}.test_seeds", self.test_seeds, "overlaps train_seeds")


@dataclass(frozen=True)
class ScenarioConfig:
    """A whole scenario: the tissue, its motion, the probe, tool, sensor, filters, robot, task."""

    name: str = "custom"
    description: str = ""
    tissue: TissueConfig = field(default_factory=TissueConfig)
    motion: MotionConfig = field(default_factory=MotionConfig)
    probe: ProbeConfig = field(default_factory=ProbeConfig)
    tool: ToolConfig = field(default_factory=ToolConfig)
    sensor: SensorConfig = field(default_factory=SensorConfig)
    filters: FilterConfig = field(default_factory=FilterConfig)
    robot: RobotConfig = field(default_factory=RobotConfig)
    task: TaskConfig = field(default_factory=TaskConfig)
    random_tissue: RandomTissueConfig | None = None

    def __post_init__(self) -> None:
        for name in ("tissue", "motion", "probe", "tool", "sensor", "filters", "robot", "task"):
            getattr(self, name).validate(name)
        if self.random_tissue is not None:
            self.random_tissue.validate("random_tissue")
        if self.probe.radius_m >= self.tool.radius_m:
            _fail(
                "probe.radius_m",
                self.probe.radius_m,
                f"must be smaller than tool.radius_m={self.tool.radius_m} (paper: r < R)",
            )
        nyquist = 0.5 / self.task.dt_s
        for path, f in (
            ("probe.frequency_hz", self.probe.frequency_hz),
            ("filters.probe_band_hz[1]", self.filters.probe_band_hz[1]),
            ("filters.control_cutoff_hz", self.filters.control_cutoff_hz),
            ("motion.frequency_hz", self.motion.max_frequency_hz()),
        ):
            if f >= nyquist:
                _fail(path, f, f"must be below the Nyquist frequency 1/(2 dt) = {nyquist} Hz")
        if not math.isfinite(self.robot.total_delay_s / self.task.dt_s):
            _fail(
                "task.dt_s",
                self.task.dt_s,
                f"is too small: robot.total_delay_s={self.robot.total_delay_s} / dt_s overflows",
            )
        if self.control_latency_ticks < 0:
            _fail(
                "robot.total_delay_s",
                self.robot.total_delay_s,
                f"is shorter than the control filter's own group delay "
                f"{self.control_filter_delay_s} s; lower filters.control_numtaps",
            )

    @property
    def control_filter_delay_s(self) -> float:
        """Group delay of the linear-phase control low-pass, s."""
        return (self.filters.control_numtaps - 1) / 2 * self.task.dt_s

    @property
    def control_latency_ticks(self) -> int:
        """Explicit command latency so that filter delay + latency = ``T_d``, ticks."""
        total = int(round(self.robot.total_delay_s / self.task.dt_s))
        return total - (self.filters.control_numtaps - 1) // 2

    @property
    def stiffness_scale(self) -> float:
        """The paper's probe-to-tool scaling ``c = R / r``."""
        return self.tool.radius_m / self.probe.radius_m
