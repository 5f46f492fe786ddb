"""A MuJoCo physics backend for the plant: the robot as a multibody on wheel-ground contacts.

The reduced model (:mod:`ddmr.model.dynamics`, SPEC §1.2) eliminates the nonholonomic
constraints: its wheels never slip, sideways or along their rolling direction.
:class:`MujocoPlant` builds the same robot as a MuJoCo model (E. Todorov, T. Erez,
Y. Tassa, "MuJoCo: A physics engine for model-based control", IROS 2012; soft contacts:
E. Todorov, "Convex and analytically-invertible dynamics with contacts and constraints",
ICRA 2014), in which the wheels are held only by Coulomb friction on the ground. With
high friction and stiff contacts it reproduces the reduced model
(``tests/model/test_mujoco_plant.py`` measures how closely); with low friction the
wheels slip and spin.

The model
---------
- The chassis: its frame at the axle midpoint C, at wheel-centre height; mass ``m_c``
  (all of it, casters included), its centre of mass ``d`` ahead of C, yaw inertia ``I_c``
  about it. Its roll and pitch inertias, which the planar model never sees, are ``I_c``
  too.
- Two wheels on hinges about the axle at ``±L`` (the right wheel on the robot's right,
  ``y = −L``): mass ``m_w``, inertia ``I_m`` about both diameters and ``I_w`` about the
  axle. The reflected rotor inertia ``N² J_m`` is the hinge's ``armature`` (so is any part
  of ``I_w`` beyond ``2 I_m``, which a rigid wheel cannot have but the parameters allow).
  A wheel's contact shape is a sphere of radius ``R``: one contact point under the hub,
  with sliding friction only (``condim 3``), i.e. the reduced model's knife-edge wheel,
  without the turning scrub of a wide tyre.
- What keeps the chassis from tipping, :attr:`MujocoSettings.support`:

  ``"level"`` (default): the chassis' roll and pitch are locked (its joints are slides
  along x, y, z and a hinge about z): ideal casters that hold it level, carry none of
  the weight and exert no force in the plane. The two wheels carry the whole weight,
  ``m g / 2`` each.

  ``"casters"``: a free joint, and two casters, frictionless spheres (``condim 1``) of
  radius ``R/4``, one ahead of and one behind the axle at ``±max(L, R, 1.5 |d|)``, rigid
  parts of the chassis (massless shapes: their mass is counted in ``m_c``). Their
  contacts are :data:`CASTER_SOFTNESS` times softer than the wheels': four supports on
  a line are statically indeterminate, and MuJoCo's contact stiffness, which scales
  with each contact's effective mass, would give the heavy chassis' casters most of the
  weight (the light wheels 1.1 of the default robot's 7.4 N). Softer, they carry about
  what a three-point support would, the front caster ``m_c g d / a`` (2.8 N; the wheels
  2.3 N each). Physical, so it departs from the reduced model: the wheels carry less
  than ``m g / 2`` (more friction is needed), and the robot can tip. Traction ``F`` at
  the ground pitches it nose-up by ``R F`` (about ``τ_R + τ_L``) against the weight's
  ``m_c g d``: beyond it the front caster lifts and the chassis rocks back onto the rear
  one (the default robot's motors give ``2 × 1.9 N m`` at stall against ``0.77 N m``).
- The DC motors are integrated here, not by MuJoCo: over each MuJoCo step the wheel
  speed is frozen and ``L_a di/dt = u − R_a i − K_b N φ̇`` is solved exactly; the step's
  mean current gives the hinge torque ``η N K_t ī − b φ̇``, applied as a generalized
  force (its reaction acts on the chassis), and the supplied and copper energies are
  the exact integrals of the exponential current. With
  :class:`~ddmr.model.plant.IdealTorque` the command is the hinge torque, clipped.
- Gravity 9.81 m/s², flat ground, wheel-ground friction :attr:`MujocoSettings.friction`.

Contacts are soft in MuJoCo: a spring-damper of time constant ``t_c`` drives each
constraint, and a convex solve stands in for complementarity (Todorov 2014). So a wheel
sinks (its rolling radius shrinks by about half the penetration), creeps under traction,
drifts sideways at about ``v ω t_c / 2`` in a turn (MuJoCo's constraint accelerations
leave out ``J̇ q̇``), and when it slides it is pushed off the ground by more than its load
(the solver trades normal force for the friction it cannot have), the more so the
shorter ``t_c``. The defaults of :class:`MujocoSettings` (``t_c`` = 2 steps, the
stiffest MuJoCo integrates: 5e-9 m of sinking; impedance 0.99; an elliptic cone with
``impratio`` 100) keep the rolling errors well under a millimetre over seconds; the
tests give the numbers.

Not modelled: rolling resistance, tyre deformation, suspension, the casters' swivel,
inertia and friction, uneven ground, motor friction other than ``b``; with
``support="level"``, the load transfer between the wheels in turns and under traction.

The friction needed: the default (paper) robot is strong for its weight. A 1 V step of
both armature voltages asks each wheel for about 1.4 N of traction against its
``m g / 2 = 3.7 N`` of load, so steps over about 2.6 V slip with ``μ = 1`` and stall
torque (``τ = 1.9 N m``, ``4.6 g``) needs ``μ ≥ 4.5``; the reduced model never slips.

``mujoco`` (the PyPI package) is imported when a :class:`MujocoPlant` is built, so that
this module imports without it.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from .._params import check_params, param
from .dynamics import effective_wheel_inertia_kgm2
from .mujoco_stepping import MujocoStepping
from .params import RobotParams
from .plant import N_STATE, Plant

GRAVITY_M_S2 = 9.81
CONES = ("elliptic", "pyramidal")
SUPPORTS = ("level", "casters")
#: MuJoCo steps a new plant takes at rest, its contacts settling, before the run starts.
SETTLE_STEPS = 500
#: The casters' contact time constant over the wheels' [-]: softer casters leave the weight on
#: the wheels as a statically determinate 3-point support would (``support="casters"``).
CASTER_SOFTNESS = 10.0
_EPS_MASS = 1e-9      # [kg] stands in for a zero mass (MuJoCo's moving bodies need one)
_EPS_INERTIA = 1e-12  # [kg m^2] likewise for a zero inertia


def _bad(name: str, value, rule: str) -> ValueError:
    return ValueError(f"MujocoSettings.{name} must be {rule}, got {value!r}.")


@dataclasses.dataclass(frozen=True, slots=True, kw_only=True)
class MujocoSettings:
    """How the MuJoCo model is built and stepped.

    Attributes
    ----------
    friction : float
        Wheel-ground sliding (Coulomb) friction coefficient [-], > 0.
    timestep_s : float
        MuJoCo's time step [s], > 0; :meth:`MujocoPlant.advance` takes whole numbers of it.
    contact_timeconst_s : float or None
        Time constant of the contacts' spring-damper (MuJoCo ``solref[0]``) [s], >= 2
        ``timestep_s`` (MuJoCo would silently raise a smaller one to that); ``None``
        (default): ``2 timestep_s``, the stiffest.
    friction_timeconst_s : float or None
        Time constant ``t_c`` of the wheels' friction constraints (MuJoCo
        ``solreffriction[0]``) [s], >= 2 ``timestep_s``; ``None`` (default): the normal
        one. Shorter holds a rolling wheel harder: C strays sideways by about
        ``(t_c/2) ∫ |v ω| dt``. Longer lets a sliding wheel's normal force overshoot less
        (with ``friction`` 0.05 and full-voltage steps the default robot hops by 2 mm at
        2 steps, by 0.08 mm at 10).
    contact_dampratio : float
        Damping ratio of the contacts, normal and frictional (``solref[1]``) [-], > 0; 1 is
        critical damping.
    contact_impedance : float
        Constraint impedance ``d`` [-] in (0, 1) (``solimp``, constant over penetration):
        the closer to 1, the harder the contacts (less creep and penetration).
    impratio : float
        Ratio of the frictional to the normal constraints' impedance (MuJoCo
        ``impratio``) [-], >= 1: larger makes the wheels creep less (elliptic cone only).
    cone : str
        Friction cone: ``"elliptic"`` (default; the exact Coulomb cone) or ``"pyramidal"``.
    support : str
        What keeps the chassis from tipping: ``"level"`` (default) or ``"casters"`` (see
        the module docstring).
    """

    friction: float = param(1.0, gt=0, description="wheel-ground Coulomb friction coefficient")
    timestep_s: float = param(1e-4, unit="s", gt=0, description="MuJoCo's time step; the control period must be "
                              "a whole number of them")
    support: str = param("level", choices=SUPPORTS, description=(
        "level: ideal casters that hold the chassis level; casters: a free body on two frictionless casters"))
    contact_timeconst_s: float | None = param(None, unit="s", gt=0, section=False, description="contacts' time constant")
    friction_timeconst_s: float | None = param(None, unit="s", gt=0, section=False,
                                               description="the wheels' friction constraints' time constant")
    contact_dampratio: float = param(1.0, gt=0, section=False, description="contacts' damping ratio")
    contact_impedance: float = param(0.99, gt=0, lt=1, description="MuJoCo solimp: closer to 1 is harder")
    impratio: float = param(100.0, ge=1, description="frictional/normal impedance ratio")
    cone: str = param("elliptic", choices=CONES, section=False, description="friction cone")

    def __post_init__(self) -> None:
        try:
            check_params(self, qualified=True)
        except TypeError as exc:                     # (a scenario's types are checked before)
            raise ValueError(str(exc)) from None
        for name in ("contact_timeconst_s", "friction_timeconst_s"):
            tc = getattr(self, name)
            if tc is not None and not tc >= 2.0 * self.timestep_s * (1.0 - 1e-12):
                raise _bad(name, tc, f"None or a finite number >= 2 timestep_s = {2.0 * self.timestep_s!r} [s]")

    def make(self, plant: Plant) -> MujocoPlant:
        """The stepped plant of ``plant`` (the Python-stepped plant protocol of
        :mod:`ddmr.sim.stepped`)."""
        return MujocoPlant(plant, self)

    def physics_steps(self, duration_s: float) -> int:
        """MuJoCo steps of a run of ``duration_s`` [s]: its own and the settling of the
        contacts when the plant is made (:data:`SETTLE_STEPS`): the work that
        :func:`ddmr.analysis.run.check_run_fits` bounds."""
        return int(round(duration_s / self.timestep_s)) + SETTLE_STEPS

    @property
    def resolved_contact_timeconst_s(self) -> float:
        """The contacts' (normal) time constant used [s]."""
        return 2.0 * self.timestep_s if self.contact_timeconst_s is None else self.contact_timeconst_s

    @property
    def resolved_friction_timeconst_s(self) -> float:
        """The wheels' friction time constant used [s]."""
        tc = self.friction_timeconst_s
        return self.resolved_contact_timeconst_s if tc is None else tc


def _f(x: float) -> str:
    return repr(float(x))


def _chassis_inertia(robot: RobotParams) -> tuple[float, float, float]:
    i_c = max(robot.chassis_inertia_kgm2, _EPS_INERTIA)
    return i_c, i_c, i_c


def build_mjcf(plant: Plant, settings: MujocoSettings = MujocoSettings()) -> str:
    """The MJCF XML of ``plant``'s robot (see the module docstring for what is where)."""
    robot, s = plant.robot, settings
    R, L, d = robot.wheel_radius_m, robot.half_track_m, robot.com_offset_m
    i_m = max(robot.wheel_inertia_diameter_kgm2, _EPS_INERTIA)
    i_w_body = min(robot.wheel_inertia_axle_kgm2, 2.0 * i_m)           # a rigid body's A + B >= C
    armature = effective_wheel_inertia_kgm2(robot, plant.motor) - i_w_body   # N² J_m and any excess
    tc, zeta, imp, mu = s.resolved_contact_timeconst_s, _f(s.contact_dampratio), _f(s.contact_impedance), _f(s.friction)

    def soft(timeconst_s):   # a contact's spring-damper and (constant) impedance
        return f'solref="{_f(timeconst_s)} {zeta}" solimp="{imp} {imp} 0.001 0.5 2"'
    pairs = [f'<pair geom1="wheel_{j}" geom2="floor" condim="3" friction="{mu} {mu} 0 0 0" {soft(tc)} '
             f'solreffriction="{_f(s.resolved_friction_timeconst_s)} {zeta}"/>' for j in "RL"]
    if s.support == "level":
        joints = "".join(f'<joint name="{n}" type="{t}" axis="{a}"/>' for n, t, a in (
            ("slide_x", "slide", "1 0 0"), ("slide_y", "slide", "0 1 0"), ("slide_z", "slide", "0 0 1"),
            ("yaw", "hinge", "0 0 1")))
        casters = ""
    else:
        joints = '<freejoint name="root"/>'
        r_c, a = 0.25 * R, max(L, R, 1.5 * abs(d))
        casters = "".join(f'\n      <geom name="caster_{n}" type="sphere" size="{_f(r_c)}" '
                          f'pos="{_f(x)} 0 {_f(r_c - R)}" contype="0" conaffinity="0"/>'
                          for n, x in (("front", a), ("back", -a)))
        pairs += [f'<pair geom1="caster_{n}" geom2="floor" condim="1" {soft(CASTER_SOFTNESS * tc)}/>'
                  for n in ("front", "back")]
    wheels = "".join(f"""
      <body name="wheel_{j}" pos="0 {_f(y)} 0">
        <joint name="hinge_{j}" type="hinge" axis="0 1 0" armature="{_f(armature)}"/>
        <inertial pos="0 0 0" mass="{_f(max(robot.wheel_mass_kg, _EPS_MASS))}"
                  diaginertia="{_f(i_m)} {_f(max(i_w_body, _EPS_INERTIA))} {_f(i_m)}"/>
        <geom name="wheel_{j}" type="sphere" size="{_f(R)}" contype="0" conaffinity="0"/>
      </body>""" for j, y in (("R", -L), ("L", L)))
    i_c = " ".join(_f(x) for x in _chassis_inertia(robot))
    return f"""<mujoco model="ddmr">
  <option timestep="{_f(s.timestep_s)}" gravity="0 0 {-GRAVITY_M_S2}" integrator="Euler"
          cone="{s.cone}" impratio="{_f(s.impratio)}"
          solver="Newton" iterations="100" tolerance="1e-10"/>
  <worldbody>
    <geom name="floor" type="plane" size="0 0 1" contype="0" conaffinity="0"/>
    <body name="chassis" pos="0 0 {_f(R)}">
      {joints}
      <inertial pos="{_f(d)} 0 0" mass="{_f(robot.chassis_mass_kg)}" diaginertia="{i_c}"/>
      <geom name="deck" type="box" size="{_f(0.5 * L)} {_f(0.6 * L)} {_f(0.2 * R)}"
            contype="0" conaffinity="0" group="1"/>{casters}{wheels}
    </body>
  </worldbody>
  <contact>
    {chr(10).join('    ' + p for p in pairs).strip()}
  </contact>
</mujoco>
"""


class MujocoPlant(MujocoStepping):
    """The robot of a ddmr :class:`~ddmr.model.plant.Plant` built as a MuJoCo model:
    chassis, two hinged wheels, a support that keeps it from tipping (module docstring).

    It reads and writes ddmr's 10-entry kernel state ``(x, y, θ, v, ω, i_R, i_L, odo,
    energy, copper)`` (:mod:`ddmr.model.plant`), C's pose and velocities measured on the
    MuJoCo bodies. Start with :meth:`reset`, then call :meth:`advance` once per hold
    period of the command.
    """

    def __init__(self, plant: Plant, settings: MujocoSettings = MujocoSettings()):
        import mujoco
        if not isinstance(plant, Plant):
            raise TypeError(f"`plant` must be a Plant, got {type(plant).__name__}.")
        if not isinstance(settings, MujocoSettings):
            raise TypeError(f"`settings` must be a MujocoSettings, got {type(settings).__name__}.")
        self._mj, self._plant, self._settings, self._robot = mujoco, plant, settings, plant.robot
        self._level = settings.support == "level"
        self._xml = build_mjcf(plant, settings)
        self._model = m = mujoco.MjModel.from_xml_string(self._xml)
        self._data = mujoco.MjData(m)
        self._chassis = m.body("chassis").id
        self._dof_r, self._dof_l = (int(m.jnt_dofadr[m.joint(f"hinge_{j}").id]) for j in "RL")
        self._qpos_r, self._qpos_l = (int(m.jnt_qposadr[m.joint(f"hinge_{j}").id]) for j in "RL")
        self._c = c = plant.consts()
        if plant.is_dc:
            k = settings.timestep_s * c.R_a / c.L_a
            self._decay = math.exp(-k)                         # the current's decay over a step
            self._mean = -math.expm1(-k) / k                   # mean of e^{-t/T} over a step
            self._mean2 = -math.expm1(-2.0 * k) / (2.0 * k)    # mean of e^{-2t/T}
        # settle at rest once, to start every run at the resting height (and tilt)
        self._rest = None
        self.reset(np.zeros(N_STATE))
        self.advance(np.zeros(N_STATE), 0.0, 0.0, SETTLE_STEPS * settings.timestep_s)
        q = self._data.qpos
        if self._level:
            self._rest = (float(q[2]) + plant.robot.wheel_radius_m, None)   # the slide moves from z = R
        else:
            yaw = self._yaw(q)
            tilt = np.empty(4)
            mujoco.mju_mulQuat(tilt, np.array([math.cos(yaw / 2), 0.0, 0.0, -math.sin(yaw / 2)]), q[3:7])
            self._rest = (float(q[2]), tilt)
        self.reset(np.zeros(N_STATE))

    # -- the model ----------------------------------------------------------------------

    @property
    def mjcf(self) -> str:
        """The generated MJCF XML (as built: :meth:`set_robot` edits the compiled model)."""
        return self._xml

    @property
    def model(self):
        """The compiled ``mujoco.MjModel``."""
        return self._model

    @property
    def data(self):
        """The ``mujoco.MjData`` being stepped."""
        return self._data

    @property
    def settings(self) -> MujocoSettings:
        return self._settings

    @property
    def robot(self) -> RobotParams:
        """The robot now (after any :meth:`set_robot`)."""
        return self._robot

    def set_robot(self, robot: RobotParams) -> None:
        """A payload landed: take ``robot``'s chassis mass, centre-of-mass offset and chassis
        inertia (e.g. from :meth:`RobotParams.with_payload`). The velocities are unchanged:
        the payload moves with the robot as it lands (``Payload(landing="with_robot")``;
        follow with :meth:`scale_velocities` for a landing from rest). The wheels and the
        track cannot change (``ValueError`` naming the field); with ``support="casters"``
        the casters stay where they were built.
        """
        if not isinstance(robot, RobotParams):
            raise TypeError(f"`robot` must be a RobotParams, got {type(robot).__name__}.")
        for name in ("wheel_mass_kg", "wheel_inertia_axle_kgm2", "wheel_inertia_diameter_kgm2",
                     "wheel_radius_m", "half_track_m"):
            if getattr(robot, name) != getattr(self._robot, name):
                raise ValueError(f"set_robot changes only the chassis, but `{name}` differs: "
                                 f"{getattr(robot, name)!r}, built with {getattr(self._robot, name)!r}.")
        m, b = self._model, self._chassis
        m.body_mass[b] = robot.chassis_mass_kg
        m.body_ipos[b] = (robot.com_offset_m, 0.0, 0.0)
        m.body_inertia[b] = _chassis_inertia(robot)
        self._mj.mj_setConst(m, self._mj.MjData(m))     # the derived constants (on scratch data)
        self._robot = robot
