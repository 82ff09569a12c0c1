"""Flight after the complete loss of one rotor: the relaxed hover, yaw given up.

After Mueller and D'Andrea, "Stability and control of a quadrocopter despite the complete
loss of one, two, or three propellers" (ICRA 2014), in this plant's equations
(``simulator/plant.py``; the derivation, the equilibrium and what is stable: docs/model.md,
"Flight after losing a rotor"). With rotor k gone, no rotor pair balances the reaction
torques any more: the vehicle spins about the vertical at the rate where the yaw drag
``Caz r|r|`` balances the two side rotors' torque, and the thrust direction is controlled by
what is left:

- the **side pair** (the neighbours of k, spinning the same way) carries the weight and its
  thrust difference is the one two-sided torque;
- the **opposite rotor** balances the lost rotor's axis: in this plant the balance needs
  no thrust (an equilibrium has zero roll and pitch rates, so zero torque on that axis), so
  it only pushes one way, when the reduced-attitude state asks for that sign;
- the spin couples the roll and pitch rates (rotor gyroscopic term ``Jr Omega_r`` and the
  ``(Iz - I) r`` term of Euler's equations), which is what makes the attitude controllable
  with one torque: ``p' = -K q + u_p / I``, ``q' = K p + u_q / I``,
  ``K = (Jr Omega_r + (Iz - I) r) / I``.

In the frame rotated so that the lost rotor sits at the front (rotor 1's place), the
two-sided torque acts on roll (tilde) and the one-sided one on pitch. The law places the
three poles of the chain ``theta~ -> q~ -> p~`` (``theta~''' = -a0 theta~ - a1 theta~' -
a2 theta~''``); the roll tilt then settles where the invariant ``c = q~ - K phi~`` leaves it
(``phi~ = -c/K``), a constant tilt that only turns the thrust around a small cone; the
opposite rotor drives ``c`` to zero when ``c < 0``. The collective holds a descent speed.
Horizontal position is not held: the spin turns any body-fixed tilt around, and tilting
the thrust on average needs an oscillating torque on the one-sided axis too
(docs/model.md works out the bound). Pure: state in, rotor speeds out.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from sil_contract.airframe import Airframe

# the rotation that brings rotor k to the front, as (cos, sin) of the complex factor i^(k-1)
_ROT = {1: (1.0, 0.0), 2: (0.0, 1.0), 3: (-1.0, 0.0), 4: (0.0, -1.0)}


def neighbours(k: int) -> tuple[int, int, int]:
    """(plus, minus, opposite) rotors of lost rotor ``k`` (1..4): the side pair's torque
    about the rotated roll axis is ``l (T_plus - T_minus)``."""
    return (k + 2) % 4 + 1, k % 4 + 1, (k + 1) % 4 + 1


def spin_sign(k: int) -> float:
    """Sign of the yaw rate the vehicle settles at without rotor ``k``: rotors 1 and 3 push
    yaw positive (eq. 17: u4 = d (w1^2 - w2^2 + w3^2 - w4^2)), so losing one of them spins
    the vehicle negative."""
    return -1.0 if k in (1, 3) else 1.0


class Equilibrium(NamedTuple):
    """The relaxed hover of one lost rotor (level, descending at ``vz``)."""

    side_thrust: float  # each side rotor [N]
    opposite_thrust: float  # the opposite rotor [N]
    r: float  # yaw rate [rad/s]
    omega_r: float  # Omega_r = w1 - w2 + w3 - w4 [rad/s]
    K: float  # roll/pitch rate coupling [rad/s]
    w_side: float  # each side rotor's speed [rad/s]


def equilibrium(af: Airframe, k: int, vz: float = 0.0) -> Equilibrium:
    """The relaxed hover from the plant's equations (``vz`` [m/s]: vertical speed, < 0 down).

    Vertical: ``2 T = m g + Cdz vz`` (level); roll and pitch: zero rates and zero torque, so
    the opposite rotor gives none (``T_opp = 0``) and the side pair is balanced; yaw:
    ``(d/b)(2 T) = Caz r^2`` with the sign of :func:`spin_sign`; the coupling ``K`` from the
    rotor speeds and ``r``."""
    T = 0.5 * (af.m * af.g + af.Cdz * vz)
    s = spin_sign(k)
    r = s * math.sqrt(af.d / af.b * 2.0 * T / af.Caz)
    w = math.sqrt(T / af.b)
    omega_r = 2.0 * w * s  # the two side rotors' speeds, with their sign in Omega_r
    inertia = 0.5 * (af.Ix + af.Iy)
    K = (af.Jr * omega_r + (af.Iz - inertia) * r) / inertia
    return Equilibrium(T, 0.0, r, omega_r, K, w)


class Output(NamedTuple):
    w: tuple  # rotor speed commands [rad/s] (the lost rotor 0)
    u1: float  # collective [N]
    torque_side: float  # two-sided torque about the rotated roll axis [N m]
    torque_opp: float  # one-sided torque about the rotated pitch axis [N m]
    K: float  # the rate coupling used [rad/s]
    c: float  # the invariant q~ - K phi~ [rad/s]


class RelaxedHover:
    """The reduced-attitude law for one lost rotor (``lost`` 1..4)."""

    def __init__(self, af: Airframe, lost: int, pole: float = 4.0, c_gain: float = 3.0,
                 kv: float = 2.5, k_min: float = 3.0):
        if lost not in _ROT:
            raise ValueError(f"lost rotor must be 1..4, got {lost!r}")
        self.af = af
        self.lost = lost
        self.pole = pole  # triple pole of the controllable chain [rad/s]
        self.c_gain = c_gain  # how fast the opposite rotor drives c to 0 [1/s]
        self.kv = kv  # vertical speed gain [1/s]
        self.k_min = k_min  # smallest |K| the chain's gains divide by [rad/s]

    def update(self, X: tuple, w_meas: tuple, vz_ref: float) -> Output:
        """One step: hold the thrust axis up, descend at ``vz_ref`` [m/s] (< 0 down)."""
        af = self.af
        _, _, _, _, _, dz, phi, p, theta, q, _, r = X
        ca, sa = _ROT[self.lost]
        # rotated reduced attitude: (phi~ + i theta~) = i^(k-1) (phi + i theta), same for rates
        ph, th = ca * phi - sa * theta, sa * phi + ca * theta
        pr, qr = ca * p - sa * q, sa * p + ca * q
        inertia = 0.5 * (af.Ix + af.Iy)
        w1, w2, w3, w4 = w_meas
        omega_r = w1 - w2 + w3 - w4
        K = (af.Jr * omega_r + (af.Iz - inertia) * r) / inertia
        s = spin_sign(self.lost)
        K = s * max(K * s, self.k_min)  # the settled sign; never divide by ~0 while spinning up
        lam = self.pole
        a0, a1, a2 = lam ** 3, 3.0 * lam * lam, 3.0 * lam
        v = K * qr - (a0 * th + a1 * qr + a2 * K * pr) / K
        tau_side = inertia * v + af.Cax * pr * abs(pr)
        c = qr - K * ph
        tau_opp = max(0.0, -self.c_gain * inertia * c)
        # collective: vertical speed loop, thrust projected on the vertical (tilt capped)
        tilt_cos = max(math.cos(phi) * math.cos(theta), 0.7)
        az = self.kv * (vz_ref - dz)
        u1 = af.m * (af.g + az) + af.Cdz * dz
        u1 = max(u1, 0.0) / tilt_cos
        return Output(self._allocate(u1, tau_side, tau_opp), u1, tau_side, tau_opp, K, c)

    def _allocate(self, u1: float, tau_side: float, tau_opp: float) -> tuple:
        """Rotor speeds: lost 0, opposite from its one-sided torque, side pair from the
        collective and the difference; the difference (attitude) has priority."""
        af = self.af
        t_min, t_max = af.b * af.w_min ** 2, af.b * af.w_max ** 2
        plus, minus, opp = neighbours(self.lost)
        t_opp = min(tau_opp / af.l, t_max)
        total = u1 - t_opp
        half = min(abs(tau_side) / (2.0 * af.l), 0.5 * (t_max - t_min))
        half = math.copysign(half, tau_side)
        mean = min(max(0.5 * total, t_min + abs(half)), t_max - abs(half))
        w = [0.0] * 4
        w[plus - 1] = math.sqrt((mean + half) / af.b)
        w[minus - 1] = math.sqrt((mean - half) / af.b)
        w[opp - 1] = math.sqrt(t_opp / af.b)
        return tuple(w)
