"""Four-degree-of-freedom dynamics of a BlueROV2-class vehicle.

The simulated autopilot (:mod:`drivers.sim.autopilot`) turns pilot input
into a body-frame force/torque demand; this module integrates the vehicle's
response in surge, sway, heave and yaw. Roll and pitch are taken as
passively stable and held at zero (the BlueROV2's centre of buoyancy sits
well above its centre of gravity).

Model (Fossen, *Handbook of Marine Craft Hydrodynamics and Motion Control*,
2011, §6-7, diagonal mass and damping, centre of gravity at the origin),
body velocities ``u, v, w`` (m/s, forward/right/down) and yaw rate ``r``
(rad/s, clockwise seen from above)::

    (m + Xa) u' =  X + (m + Ya) v r - (Xu + Xuu |u|) u
    (m + Ya) v' =  Y - (m + Xa) u r - (Yv + Yvv |v|) v
    (m + Za) w' =  Z - B            - (Zw + Zww |w|) w
    (Iz + Na) r' = N - (Ya - Xa) u v - (Nr + Nrr |r|) r

where ``Xa..Na`` are the added-mass magnitudes, ``B`` the net buoyancy
(positive = floats up, i.e. towards -z) and the last terms the linear plus
quadratic drag. Kinematics: ``x' = u cos(yaw) - v sin(yaw)``,
``y' = u sin(yaw) + v cos(yaw)``, ``z' = w``, ``yaw' = r`` (NED, yaw from
north clockwise). The vehicle cannot leave the water: at ``z = 0`` an
upward velocity is stopped.

Parameters: mass, inertia, added mass and drag are the identified values for
the (non-Heavy) BlueROV2 of C.-J. Wu, *6-DoF Modelling and Control of a
Remotely Operated Vehicle*, MSc thesis, Flinders University, 2018 (also
tabulated in von Benzon et al., "An Open-Source Benchmark Simulator: Control
of a BlueROV2 Underwater Robot", J. Mar. Sci. Eng. 10(12):1898, 2022).
The thrust limits are *effective* forces: bollard thrust of four vectored
T200s is higher (about 100 N), but the propellers lose thrust with speed;
we size the limit so that full forward thrust gives Blue Robotics' quoted top
speed of about 1.5 m/s against Wu's drag. Sway uses the surge limit
(symmetric vectored frame); heave has two vertical thrusters and about
0.9 m/s. Each thruster group follows its demand with a first-order lag (T200
spin-up, ~0.1 s).

Yaw is calibrated to ArduSub SITL (ArduPilot 4.7.0-dev, vectored frame),
measured with the same probe (issue 11): MANUAL_CONTROL ``r = +400`` in
MANUAL — a yaw demand of 0.2 at the default pilot gain — turns SITL at
27 °/s (this model before calibration: 48 °/s). SITL's submarine model
(``libraries/SITL/SIM_Submarine.cpp``) makes each thruster's thrust
``output·|output|·thrust``, quadratic in the command (a T200's curve is close
to that), against quadratic drag, so its steady yaw rate grows in proportion
to the demand. The yaw torque here follows the same curve,
``N = max_torque_yaw_nm · d·|d|``, with the maximum sized so that ``d = 0.2``
gives 27 °/s against Wu's yaw drag (0.07·0.471 + 1.55·0.471² = 0.377 N m =
0.04·N_max → N_max = 9.43 N m; full yaw ≈ 2.4 rad/s, where SITL's
proportional law extrapolates to 2.36 rad/s). Surge, sway and heave keep
the linear effective-force model above: the SITL measurements give no
figure for them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class DynamicsParams:
    """Physical parameters of the simulated vehicle (SI units).

    Drag and added-mass coefficients are positive magnitudes; see the module
    docstring for sources.
    """

    mass_kg: float = 11.5
    yaw_inertia_kgm2: float = 0.16
    added_mass_surge_kg: float = 5.5
    added_mass_sway_kg: float = 12.7
    added_mass_heave_kg: float = 14.57
    added_inertia_yaw_kgm2: float = 0.12
    drag_linear_surge: float = 4.03  #: N s/m
    drag_linear_sway: float = 6.22
    drag_linear_heave: float = 5.18
    drag_linear_yaw: float = 0.07  #: N m s/rad
    drag_quadratic_surge: float = 18.18  #: N s^2/m^2
    drag_quadratic_sway: float = 21.66
    drag_quadratic_heave: float = 36.99
    drag_quadratic_yaw: float = 1.55  #: N m s^2/rad^2
    max_force_surge_n: float = 47.0
    """Effective full-thrust surge force: 4.03*1.5 + 18.18*1.5**2 ≈ 47 N → 1.5 m/s."""
    max_force_sway_n: float = 47.0
    max_force_heave_n: float = 33.0
    """Two vertical thrusters: 5.18*0.88 + 36.99*0.88**2 ≈ 33 N → ~0.9 m/s."""
    max_torque_yaw_nm: float = 9.43
    """Yaw torque at full demand; the torque is ``max_torque_yaw_nm · d·|d|`` (quadratic
    thruster curve, as ArduSub SITL's): d = 0.2 → 0.377 N m → 27 °/s (SITL's figure)."""
    net_buoyancy_n: float = 1.0
    """Slightly positive, as BlueROV2 pilots trim theirs (≈100 g of lift)."""
    thruster_time_constant_s: float = 0.1
    max_substep_s: float = 0.02
    """Integration step bound: below half the fastest time constant (yaw, ~40 ms
    at 2.4 rad/s), where semi-implicit Euler is stable and close to exact."""


@dataclass
class VehicleState:
    """True vehicle state, read in-process by the simulated world and camera.

    Position in local NED metres from the origin at the surface (``z`` is
    depth, positive down), ``yaw`` in radians from north, clockwise, wrapped
    to (-pi, pi]; velocities in the body frame.
    """

    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    yaw: float = 0.0
    u: float = 0.0
    v: float = 0.0
    w: float = 0.0
    r: float = 0.0

    @property
    def depth(self) -> float:
        return self.z

    @property
    def velocity_ned(self) -> tuple[float, float, float]:
        """Velocity in the NED frame (m/s)."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return (self.u * c - self.v * s, self.u * s + self.v * c, self.w)

    def copy(self) -> "VehicleState":
        return VehicleState(self.x, self.y, self.z, self.yaw, self.u, self.v, self.w, self.r)


@dataclass(frozen=True)
class Wrench:
    """Normalised body-frame demand in [-1, 1]: surge (forward), sway (right),
    heave (up) and yaw (clockwise)."""

    surge: float = 0.0
    sway: float = 0.0
    heave: float = 0.0
    yaw: float = 0.0


ZERO_WRENCH = Wrench()


def wrap_angle(angle: float) -> float:
    """Wrap an angle to (-pi, pi]."""
    wrapped = math.remainder(angle, 2.0 * math.pi)
    return math.pi if wrapped == -math.pi else wrapped


def saturate_horizontal(demand: Wrench) -> Wrench:
    """Share the four horizontal thrusters between surge, sway and yaw.

    In the vectored frame every horizontal thruster contributes to all
    three, so their normalised demands must sum to at most one; when they
    exceed it the mixer scales them down together (as ArduSub's motor
    library does), keeping the direction of the demand.
    """
    clip = lambda value: max(-1.0, min(1.0, value))
    surge, sway, heave, yaw = clip(demand.surge), clip(demand.sway), clip(demand.heave), clip(demand.yaw)
    total = abs(surge) + abs(sway) + abs(yaw)
    if total > 1.0:
        surge, sway, yaw = surge / total, sway / total, yaw / total
    return Wrench(surge, sway, heave, yaw)


class VehicleDynamics:
    """Integrates :class:`VehicleState` under a normalised thrust demand.

    Args:
        params: physical parameters (BlueROV2 defaults).
        state: initial state (at rest at the origin by default).
    """

    def __init__(self, params: DynamicsParams | None = None, state: VehicleState | None = None):
        self.params = params or DynamicsParams()
        self.state = state.copy() if state is not None else VehicleState()
        self.state.yaw = wrap_angle(self.state.yaw)
        self.thrust = ZERO_WRENCH
        """Thrust actually produced (after the thruster lag), normalised."""
        self.water_velocity: tuple[float, float] | None = None
        """External-force hook: the water's ``(north, east)`` velocity (m/s), set
        by whoever simulates a current (drivers.sim.water.WaterCurrent). The
        body velocities are through the water (drag acts on them); the
        current carries the vehicle on top. None: still water."""

    def step(self, demand: Wrench, dt: float) -> VehicleState:
        """Advance by ``dt`` seconds under ``demand``; returns the new state."""
        if dt < 0:
            raise ValueError("dt must be non-negative")
        if dt == 0:
            return self.state
        demand = saturate_horizontal(demand)
        n = max(1, math.ceil(dt / self.params.max_substep_s - 1e-9))
        h = dt / n
        for _ in range(n):
            self._substep(demand, h)
        return self.state

    def _substep(self, demand: Wrench, h: float) -> None:
        p, s = self.params, self.state
        # First-order thruster lag, exact for a constant demand over the substep.
        a = 1.0 - math.exp(-h / p.thruster_time_constant_s) if p.thruster_time_constant_s > 0 else 1.0
        t = self.thrust
        t = Wrench(t.surge + a * (demand.surge - t.surge), t.sway + a * (demand.sway - t.sway),
                   t.heave + a * (demand.heave - t.heave), t.yaw + a * (demand.yaw - t.yaw))
        self.thrust = t

        m_u = p.mass_kg + p.added_mass_surge_kg
        m_v = p.mass_kg + p.added_mass_sway_kg
        m_w = p.mass_kg + p.added_mass_heave_kg
        i_r = p.yaw_inertia_kgm2 + p.added_inertia_yaw_kgm2
        u, v, w, r = s.u, s.v, s.w, s.r

        force_x = t.surge * p.max_force_surge_n
        force_y = t.sway * p.max_force_sway_n
        force_z = -t.heave * p.max_force_heave_n - p.net_buoyancy_n  # heave up = -z
        torque = t.yaw * abs(t.yaw) * p.max_torque_yaw_nm  # quadratic thruster curve (see above)

        du = (force_x + m_v * v * r - (p.drag_linear_surge + p.drag_quadratic_surge * abs(u)) * u) / m_u
        dv = (force_y - m_u * u * r - (p.drag_linear_sway + p.drag_quadratic_sway * abs(v)) * v) / m_v
        dw = (force_z - (p.drag_linear_heave + p.drag_quadratic_heave * abs(w)) * w) / m_w
        dr = (torque - (m_v - m_u) * u * v - (p.drag_linear_yaw + p.drag_quadratic_yaw * abs(r)) * r) / i_r

        # Semi-implicit Euler: new velocities move the vehicle.
        u, v, w, r = u + h * du, v + h * dv, w + h * dw, r + h * dr
        c, sn = math.cos(s.yaw), math.sin(s.yaw)
        s.x += h * (u * c - v * sn)
        s.y += h * (u * sn + v * c)
        if self.water_velocity is not None:
            s.x += h * self.water_velocity[0]
            s.y += h * self.water_velocity[1]
        s.z += h * w
        s.yaw = wrap_angle(s.yaw + h * r)
        if s.z < 0.0:  # at the surface: cannot fly out of the water
            s.z = 0.0
            w = max(w, 0.0)
        s.u, s.v, s.w, s.r = u, v, w, r
