"""Dispersion axes: each a named, documented quantity with its range, distribution and effect.

A campaign turns axes on (``[dispersions]`` of its TOML). Per run, each axis draws from its own
stream, ``SeedSequence([campaign seed, draw, crc32(axis name)])``, so switching one axis on or
off leaves every other axis' values unchanged, and a run's values follow from its index alone.
Python's ``hash`` is salted per process and never used.

An axis draws its value (the column the report bins and the margin is read on) and, for some,
auxiliary values (a direction, a time, which rotor); :meth:`Axis.apply` writes them into the run's
world and airframe *mappings* (the TOML forms), so the in-process replay and the two-process
stack (``sil lab replay --stack`` writes those mappings as files) build the same plant.
Larger values are worse on every axis except the factors (mass, inertia, drag, noise levels),
whose benign point is their nominal value 1 in the middle of the range.

Two estimators, two sets of axes (``Axis.estimator``). The sample of ``estimator = "truth"``
is the state with the world's ``[noise]``: the noise, bias and sensing-latency axes act on it.
With ``"ekf"`` the autopilot flies on its EKF over the sensor models (docs/sensors.md): the
sensor axes act on their ``[imu]``, ``[baro]``, ``[gps]`` and ``[mag]`` terms, and the truth
path's ``[noise]`` and ``sensing_ms`` are not read. A campaign that turns on an axis its
estimator does not read is refused (``spec.py``).
"""

from __future__ import annotations

import math
import zlib
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from simulator.sensorsuite import SensorConfig

HOVER_NED = (0.0, 0.0, -2.0)  # the scenarios' hover point, NED [m] (autopilot HOVER = NWU z 2)


@dataclass
class Context:
    """What one run's axes write into: the world and airframe mappings and scenario timing."""

    world: dict  # world TOML mapping (simulator.worldconfig.from_mapping)
    airframe: dict  # airframe mapping (sil_contract.airframe.from_mapping)
    t0: float  # sim time the scenario proper starts [s]
    window: float = 20.0  # seconds judged after t0 [s]
    gust_duration: float = 2.0  # set by the gust_duration axis, used by gust_amplitude [s]
    gust: tuple | None = None  # (amplitude, heading, start offset) from gust_amplitude
    epoch: float = 0.0  # world sim time at which the scenario's clock reads 0 [s]
    glitch_duration: float = 3.0  # set by the gps_glitch_duration axis, used by gps_glitch [s]
    glitch: tuple | None = None  # (size, heading, start offset) from gps_glitch


@dataclass(frozen=True)
class Axis:
    name: str
    unit: str
    doc: str
    default: tuple  # default range (lo, hi)
    bounds: tuple  # the widest range a campaign may ask for
    nominal: float  # the value when the axis is off (no dispersion)
    dists: tuple = ("uniform",)  # allowed distributions; the first is the default
    aux: tuple = ()  # names of the auxiliary columns
    airborne: bool = False  # needs campaign.start = "hover"
    two_sided: bool = False  # benign at nominal inside the range (factors)
    estimator: str = ""  # the estimator whose inputs it acts on: "truth", "ekf", "" (either)
    timed: bool = False  # places a world event in time (when(): the scenario's epoch matters)
    draw_aux: Callable | None = field(default=None, repr=False)  # rng -> aux values (tuple)
    apply_fn: Callable | None = field(default=None, repr=False)  # (value, aux, Context) -> None

    @property
    def key(self) -> int:
        return zlib.crc32(self.name.encode())

    def rng(self, seed: int, draw: int) -> np.random.Generator:
        return np.random.default_rng(np.random.SeedSequence([seed, draw, self.key]))

    def sample(self, seed: int, draw: int, lo: float, hi: float, dist: str) -> tuple[float, tuple]:
        """(value, aux values) of this axis for ``draw``; value in [lo, hi]."""
        rng = self.rng(seed, draw)
        if dist == "integer":
            v = float(rng.integers(math.ceil(lo), math.floor(hi), endpoint=True))
        elif dist == "loguniform":
            v = float(math.exp(rng.uniform(math.log(lo), math.log(hi))))
            v = min(max(v, lo), hi)  # exp(log(x)) may leave the range by an ulp
        else:
            v = float(rng.uniform(lo, hi))
        aux = self.draw_aux(rng) if self.draw_aux else ()
        return v, tuple(float(a) for a in aux)

    def nominal_aux(self) -> tuple:
        return (0.0,) * len(self.aux)

    def apply(self, value: float, aux: tuple, ctx: Context) -> None:
        if self.apply_fn is not None:
            self.apply_fn(value, aux, ctx)


def _sec(ctx: Context, name: str) -> dict:
    return ctx.world.setdefault(name, {})


def _scale(keys):
    def f(v, aux, ctx):
        for k in keys:
            ctx.airframe[k] = ctx.airframe[k] * v
    return f


def _heading(rng):
    return (float(rng.uniform(0.0, 360.0)),)


def _wind(v, aux, ctx):
    h = math.radians(aux[0])
    _sec(ctx, "wind")["mean_ned"] = [v * math.cos(h), v * math.sin(h), 0.0]


def _turbulence(v, aux, ctx):
    _sec(ctx, "wind")["turbulence"] = v


def _gust_duration(v, aux, ctx):
    ctx.gust_duration = v


def _gust_aux(rng):
    return (float(rng.uniform(0.0, 360.0)), float(rng.random()))


def when(ctx: Context, phase: float, length: float = 0.0) -> float:
    """World sim time of an event at ``phase`` (0..1) of the part of the judged window that
    leaves 1 s before it and 3 s (recovery) after it."""
    return ctx.epoch + ctx.t0 + 1.0 + phase * max(0.0, ctx.window - length - 4.0)


def _gust(v, aux, ctx):
    ctx.gust = (v, aux[0], aux[1])


def finish(ctx: Context) -> None:
    """Terms that need more than one axis (the gust, the GPS glitch: size and duration)."""
    if ctx.glitch is not None:
        size, heading, offset = ctx.glitch
        h = math.radians(heading)
        _sec(ctx, "gps").update(glitch_north=size * math.cos(h), glitch_east=size * math.sin(h),
                                glitch_down=0.0, glitch_time=when(ctx, offset, ctx.glitch_duration),
                                glitch_duration=ctx.glitch_duration)
    if ctx.gust is not None:
        a, heading, offset = ctx.gust
        h = math.radians(heading)
        ctx.world["gust"] = {"enabled": True, "start": when(ctx, offset, ctx.gust_duration),
                             "duration": ctx.gust_duration,
                             "amplitude_ned": [a * math.cos(h), a * math.sin(h), 0.0]}


def _tau(v, aux, ctx):
    _sec(ctx, "motors")["tau_m"] = v


def _loss_aux(rng):
    return tuple(float(x) for x in rng.random(4))  # where in the range each rotor's loss lies


def sample_rotor_loss(seed, draw, lo, hi, dist):  # four rotors; the value is the worst
    rng = AXES["rotor_loss"].rng(seed, draw)
    losses = tuple(float(lo + (hi - lo) * x) for x in rng.random(4))
    return max(losses), losses


def _rotor_loss(v, aux, ctx):
    _sec(ctx, "rotors")["efficiency"] = [1.0 - a for a in aux]


def _fault_aux(rng):
    return (float(rng.integers(1, 4, endpoint=True)), float(rng.random()))


def _fault(v, aux, ctx):
    r = _sec(ctx, "rotors")
    r["fault_rotor"], r["fault_time"], r["fault_loss"] = int(aux[0]), when(ctx, aux[1]), v


def _latency(key):
    def f(v, aux, ctx):
        _sec(ctx, "latency")[key] = v
    return f


def _com(v, aux, ctx):
    h = math.radians(aux[0])
    ctx.airframe["com_x"], ctx.airframe["com_y"] = v * math.cos(h), v * math.sin(h)


def _noise_scale(keys):
    def f(v, aux, ctx):
        n = _sec(ctx, "noise")
        for k in keys:
            n[k] = n.get(k, 0.0) * v
    return f


def _bias2(key):
    def f(v, aux, ctx):
        h = math.radians(aux[0])
        _sec(ctx, "noise")[key] = [v * math.cos(h), v * math.sin(h), 0.0]
    return f


def _sphere(rng):
    """Azimuth and elevation [deg] of a direction uniform on the sphere."""
    return (float(rng.uniform(0.0, 360.0)), float(math.degrees(math.asin(rng.uniform(-1.0, 1.0)))))


def _unit(aux) -> tuple:
    az, el = math.radians(aux[0]), math.radians(aux[1])
    return (math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el))


def _pos_bias(v, aux, ctx):
    u = _unit(aux)
    _sec(ctx, "noise")["bias_pos_ned"] = [v * a for a in u]


def _init_pos(v, aux, ctx):
    u = _unit(aux)
    ini = _sec(ctx, "initial")
    ini["pos_ned"] = [h + v * a for h, a in zip(HOVER_NED, u)]


def _init_tilt(v, aux, ctx):
    h = math.radians(aux[0])
    att = _sec(ctx, "initial").setdefault("attitude_deg", [0.0, 0.0, 0.0])
    att[0], att[1] = v * math.cos(h), v * math.sin(h)


def _sign(rng):
    return (1.0 if rng.random() < 0.5 else -1.0,)


def _init_yaw(v, aux, ctx):
    att = _sec(ctx, "initial").setdefault("attitude_deg", [0.0, 0.0, 0.0])
    att[2] = v * aux[0]


def _factor(section: str, keys):
    """A factor on the base world's ``[section]`` sensor terms (the model's default where the
    world leaves one out; a vector term: every entry)."""
    defaults = getattr(SensorConfig(), section)

    def f(v, aux, ctx):
        sec = _sec(ctx, section)
        for k in keys:
            x = sec.get(k, getattr(defaults, k))
            sec[k] = [a * v for a in x] if isinstance(x, (list, tuple)) else x * v
    return f


def _glitch(v, aux, ctx):
    ctx.glitch = (v, aux[0], aux[1])


def _glitch_duration(v, aux, ctx):
    ctx.glitch_duration = v


def _gps_latency(v, aux, ctx):
    _sec(ctx, "gps")["latency"] = v / 1000.0


_LIST = [
    Axis("mass", "x", "plant mass factor (the controller keeps the nominal mass)", (0.8, 1.2), (0.3, 3.0), 1.0,
         ("uniform", "loguniform"), two_sided=True, apply_fn=_scale(("m",))),
    Axis("inertia", "x", "plant inertia factor, Ix, Iy and Iz alike", (0.7, 1.3), (0.3, 3.0), 1.0,
         ("uniform", "loguniform"), two_sided=True, apply_fn=_scale(("Ix", "Iy", "Iz"))),
    Axis("drag", "x", "translational drag factor, Cdx, Cdy and Cdz alike", (0.5, 2.0), (0.1, 10.0), 1.0,
         ("loguniform", "uniform"), two_sided=True, apply_fn=_scale(("Cdx", "Cdy", "Cdz"))),
    Axis("wind", "m/s", "mean wind speed, horizontal, blowing toward a uniform heading (aux)",
         (0.0, 8.0), (0.0, 30.0), 0.0, aux=("wind_heading_deg",), draw_aux=_heading, apply_fn=_wind),
    Axis("turbulence", "m/s", "Dryden turbulence intensity W20 (light 7.7, moderate 15.4, severe 23.2)",
         (0.0, 15.4), (0.0, 30.0), 0.0, apply_fn=_turbulence),
    Axis("gust_amplitude", "m/s", "1-cosine gust peak, horizontal, uniform heading, at a uniform "
         "phase of the judged window leaving 1 s before and 3 s after it (aux)", (0.0, 10.0), (0.0, 30.0), 0.0,
         aux=("gust_heading_deg", "gust_phase"), draw_aux=_gust_aux, timed=True, apply_fn=_gust),
    Axis("gust_duration", "s", "1-cosine gust length (with gust_amplitude; 2 s when off)", (0.5, 4.0),
         (0.1, 10.0), 2.0, apply_fn=_gust_duration),
    Axis("tau_m", "s", "motor time constant (first-order lag of each rotor)", (0.0, 0.05), (0.0, 0.2), 0.0,
         apply_fn=_tau),
    Axis("rotor_loss", "", "efficiency lost by each rotor (thrust and torque), drawn per rotor; the "
         "value is the worst rotor's (aux: each rotor's)", (0.0, 0.3), (0.0, 0.9), 0.0,
         aux=("rotor_loss_1", "rotor_loss_2", "rotor_loss_3", "rotor_loss_4"), apply_fn=_rotor_loss),
    Axis("rotor_fault", "", "efficiency one rotor loses when it fails (1 = gone); which rotor and "
         "when (uniform phase of the judged window, 1 s in, 3 s before its end) are aux", (0.3, 1.0), (0.0, 1.0), 0.0,
         aux=("fault_rotor", "fault_phase"), draw_aux=_fault_aux, timed=True, apply_fn=_fault),
    Axis("act_latency", "ms", "actuator delay, sample to rotor command, whole physics steps",
         (0.0, 20.0), (0.0, 100.0), 0.0, ("integer",), apply_fn=_latency("actuator_ms")),
    Axis("sense_latency", "ms", "age of the state a sample carries, whole physics steps (truth path)",
         (0.0, 20.0), (0.0, 100.0), 0.0, ("integer",), estimator="truth", apply_fn=_latency("sensing_ms")),
    Axis("com_offset", "m", "centre of mass offset in the body x-y plane, uniform direction (aux)",
         (0.0, 0.02), (0.0, 0.1), 0.0, aux=("com_dir_deg",), draw_aux=_heading, apply_fn=_com),
    Axis("imu_noise", "x", "factor on the base world's attitude and rate noise sigmas (truth path)",
         (0.0, 3.0), (0.0, 20.0), 1.0, two_sided=True, estimator="truth",
         apply_fn=_noise_scale(("sigma_att", "sigma_rate"))),
    Axis("pos_noise", "x", "factor on the base world's position and velocity noise sigmas (truth path)",
         (0.0, 3.0), (0.0, 20.0), 1.0, two_sided=True, estimator="truth",
         apply_fn=_noise_scale(("sigma_pos", "sigma_vel"))),
    Axis("imu_bias", "deg", "roll/pitch attitude bias (misaligned IMU), uniform direction (aux; truth path)",
         (0.0, 2.0), (0.0, 20.0), 0.0, aux=("imu_bias_dir_deg",), draw_aux=_heading, estimator="truth",
         apply_fn=_bias2("bias_att_deg")),
    Axis("gyro_bias", "deg/s", "roll/pitch rate bias, uniform direction (aux; truth path)", (0.0, 1.0),
         (0.0, 20.0), 0.0, aux=("gyro_bias_dir_deg",), draw_aux=_heading, estimator="truth",
         apply_fn=_bias2("bias_rate_deg_s")),
    Axis("pos_bias", "m", "position bias of the position source, direction uniform on the sphere (aux; "
         "truth path)", (0.0, 0.1), (0.0, 5.0), 0.0, aux=("pos_bias_az_deg", "pos_bias_el_deg"),
         draw_aux=_sphere, estimator="truth", apply_fn=_pos_bias),
    # the sensor models' terms (estimator "ekf"; docs/sensors.md): factors on the base world's
    Axis("imu_sensor_noise", "x", "factor on the IMU's noise densities and bias random walks, gyro and "
         "accelerometer alike ([imu])", (0.0, 3.0), (0.0, 20.0), 1.0, two_sided=True, estimator="ekf",
         apply_fn=_factor("imu", ("gyro_noise_density", "gyro_bias_walk", "accel_noise_density",
                                  "accel_bias_walk"))),
    Axis("gps_noise", "x", "factor on the GPS's white and correlated position noise and velocity noise "
         "([gps]; the accuracies it reports follow)", (0.0, 3.0), (0.0, 20.0), 1.0, two_sided=True,
         estimator="ekf", apply_fn=_factor("gps", ("noise_h", "noise_v", "drift_h", "drift_v",
                                                   "vel_noise_h", "vel_noise_v"))),
    Axis("baro_noise", "x", "factor on the barometer's noise and drift random walk ([baro])", (0.0, 3.0),
         (0.0, 20.0), 1.0, two_sided=True, estimator="ekf", apply_fn=_factor("baro", ("noise", "drift_walk"))),
    Axis("mag_noise", "x", "factor on the magnetometer's noise and bias random walk ([mag])", (0.0, 3.0),
         (0.0, 20.0), 1.0, two_sided=True, estimator="ekf", apply_fn=_factor("mag", ("noise", "bias_walk"))),
    Axis("mag_interference", "x", "factor on the field of the motor currents at hover load ([mag] "
         "motor_interference, FRD)", (0.0, 5.0), (0.0, 25.0), 1.0, two_sided=True, estimator="ekf",
         apply_fn=_factor("mag", ("motor_interference",))),
    Axis("gps_latency", "ms", "age of a GPS fix when delivered ([gps] latency; the EKF assumes "
         "EKF2_GPS_DELAY 110 ms)", (60.0, 200.0), (0.0, 1000.0), 110.0, two_sided=True, estimator="ekf",
         apply_fn=_gps_latency),
    Axis("gps_glitch", "m", "GPS position jump, horizontal, uniform heading, at a uniform phase of the "
         "judged window leaving 1 s before and 3 s after it (aux), for gps_glitch_duration", (0.0, 20.0),
         (0.0, 500.0), 0.0, aux=("gps_glitch_heading_deg", "gps_glitch_phase"), draw_aux=_gust_aux,
         estimator="ekf", timed=True, apply_fn=_glitch),
    Axis("gps_glitch_duration", "s", "how long the GPS glitch lasts (with gps_glitch; 3 s when off)",
         (0.5, 5.0), (0.1, 30.0), 3.0, estimator="ekf", apply_fn=_glitch_duration),
    Axis("init_pos", "m", "initial position error from the hover point, uniform direction on the "
         "sphere (aux); needs start = hover", (0.0, 1.0), (0.0, 1.5), 0.0,
         aux=("init_pos_az_deg", "init_pos_el_deg"), airborne=True, draw_aux=_sphere, apply_fn=_init_pos),
    Axis("init_tilt", "deg", "initial tilt, uniform direction (aux); needs start = hover", (0.0, 30.0),
         (0.0, 80.0), 0.0, aux=("init_tilt_dir_deg",), airborne=True, draw_aux=_heading, apply_fn=_init_tilt),
    Axis("init_yaw", "deg", "initial heading error, either sign (aux); needs start = hover", (0.0, 45.0),
         (0.0, 180.0), 0.0, aux=("init_yaw_sign",), airborne=True, draw_aux=_sign, apply_fn=_init_yaw),
]

AXES: dict[str, Axis] = {a.name: a for a in _LIST}


def sample(axis: Axis, seed: int, draw: int, lo: float, hi: float, dist: str) -> tuple[float, tuple]:
    """The axis' (value, aux) for ``draw``, in [lo, hi]."""
    if axis.name == "rotor_loss":
        return sample_rotor_loss(seed, draw, lo, hi, dist)
    return axis.sample(seed, draw, lo, hi, dist)


def table() -> str:
    """The axes as a text table (``sil lab campaign --list-axes``)."""
    rows = [f"{'axis':19} {'unit':6} {'default range':16} {'bounds':14} {'nominal':8} {'estimator':9} "
            "description"]
    for a in _LIST:
        rows.append(f"{a.name:19} {a.unit or '-':6} {f'{a.default[0]:g} .. {a.default[1]:g}':16} "
                    f"{f'{a.bounds[0]:g} .. {a.bounds[1]:g}':14} {a.nominal:<8g} {a.estimator or 'either':9} "
                    f"{a.doc}"
                    + (f" [{', '.join(a.dists)}]" if len(a.dists) > 1 else ""))
    return "\n".join(rows)
