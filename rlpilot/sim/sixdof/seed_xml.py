"""The seed aircraft (``rlpilot/data/aircraft.toml``) written as a JSBSim aircraft file.

One generator for both uses (English units, as JSBSim's own files):

- ``six_dof=False``: the longitudinal check's aircraft (``tools/jsbsim_compare.py``): lift,
  drag and pitching moment of ``[aero]``, the elevator set directly on
  ``fcs/elevator-pos-rad``, the throttle on ``rlpilot/throttle``;
- ``six_dof=True``: the 6-DOF aircraft, adding ``[lateral]`` (side force, rolling and yawing
  moments in stability axes), the product of inertia ``ixz`` (+∫xz dm,
  ``negated_crossproduct_inertia="false"``) and a flight control system that turns JSBSim's
  normalised commands into surface angles: ``fcs/elevator-pos-rad = fcs/elevator-cmd-norm ×
  [actuator] limit``, ``fcs/left-aileron-pos-rad`` and ``fcs/rudder-pos-rad`` likewise with ``[aileron]`` and ``[rudder]`` limits
  (rlpilot's actuator, upstream, saturates, rate-limits and lags); ``fcs/throttle-cmd-norm``
  drives the thrust.

Lift, drag and moments are functions of ``aero/qbar-psf``, ``metrics/Sw-sqft``, α, β, the
aerodynamic body rates × ``aero/ci2vel`` or ``aero/bi2vel`` and the surface positions, with CL
written out inside the drag (a top-level function would be one step stale). Thrust is an
external BODY +x force at the c.g. with rlpilot's propulsion law (``[propulsion]``: power ×
efficiency / max(V, min speed)); c.g., aerodynamic reference and thrust point coincide.
``planet="flat"`` adds a non-rotating planet of radius 10^5 km, no J2, with GM such that g is
the config's at ``START_ALT_M`` (the longitudinal check's earth); ``None`` leaves the planet to
the caller (:func:`rlpilot.sim.sixdof.fdm.planet_xml`).
"""

from __future__ import annotations

import math

from rlpilot.sim.aircraft import AircraftConfig

FT = 0.3048                      # m per ft
LBF = 4.4482216152605            # N per lbf
SLUG = 14.59390293720636         # kg per slug
SLUG_FT2 = SLUG * FT * FT        # kg m^2 per slug ft^2
RADIUS_M = 1.0e8                 # the flat planet's radius
START_ALT_M = 1000.0             # where the flat planet's g is the config's


def flat_planet_xml(cfg: AircraftConfig) -> str:
    """A non-rotating, spherical planet without J2, radius 10^5 km, g = the config's at
    ``START_ALT_M`` (flat within 10^-5 of g over a flight)."""
    gm = cfg.flight_condition.gravity_m_s2 * (RADIUS_M + START_ALT_M) ** 2
    return f"""  <planet name="flat">
    <semimajor_axis unit="M">{RADIUS_M!r}</semimajor_axis>
    <semiminor_axis unit="M">{RADIUS_M!r}</semiminor_axis>
    <rotation_rate unit="RAD/SEC">0.0</rotation_rate>
    <GM unit="FT3/SEC2">{gm / FT**3!r}</GM>
    <J2>0.0</J2>
  </planet>
"""


def _lateral_axes(cfg: AircraftConfig) -> str:
    la = cfg.lateral
    beta = "<property>aero/beta-rad</property>"
    p = "<property>velocities/p-aero-rad_sec</property><property>aero/bi2vel</property>"
    r = "<property>velocities/r-aero-rad_sec</property><property>aero/bi2vel</property>"
    da, dr = "<property>fcs/left-aileron-pos-rad</property>", "<property>fcs/rudder-pos-rad</property>"
    qsb = "<property>aero/qbar-psf</property><property>metrics/Sw-sqft</property><property>metrics/bw-ft</property>"

    def terms(*pairs: tuple[float, str]) -> str:
        return "".join(f"\n          <product><value>{c!r}</value>{x}</product>" for c, x in pairs)

    return f"""    <axis name="SIDE">
      <function name="aero/force/side"><product><property>aero/qbar-psf</property><property>metrics/Sw-sqft</property>
        <sum>{terms((la.cy_beta, beta), (la.cy_dr, dr))}</sum></product></function>
    </axis>
    <axis name="ROLL" frame="STABILITY">
      <function name="aero/moment/roll"><product>{qsb}
        <sum>{terms((la.cl_beta, beta), (la.cl_p, p), (la.cl_r, r), (la.cl_da, da), (la.cl_dr, dr))}</sum></product></function>
    </axis>
    <axis name="YAW" frame="STABILITY">
      <function name="aero/moment/yaw"><product>{qsb}
        <sum>{terms((la.cn_beta, beta), (la.cn_p, p), (la.cn_r, r), (la.cn_da, da), (la.cn_dr, dr))}</sum></product></function>
    </axis>
"""


def _fcs(cfg: AircraftConfig) -> str:
    """cmd-norm (−1..1) × the servo's travel [rad] = the surface position (a pure gain)."""
    out = []
    for name, act in (("elevator", cfg.actuator), ("aileron", cfg.aileron), ("rudder", cfg.rudder)):
        out.append(f"""    <channel name="{name}">
      <pure_gain name="fcs/{name}-rlpilot"><input>fcs/{name}-cmd-norm</input><gain>{act.limit_rad!r}</gain>
        <output>fcs/{"left-aileron" if name == "aileron" else name}-pos-rad</output></pure_gain>
    </channel>
""")
    return '  <flight_control name="rlpilot">\n' + "".join(out) + "  </flight_control>\n"


def aircraft_xml(cfg: AircraftConfig, six_dof: bool = False, planet: str | None = "flat") -> str:
    """The seed aircraft as a JSBSim aircraft file: the longitudinal check's (``six_dof=False``,
    byte for byte what it always was) or the 6-DOF aircraft (module docstring)."""
    af, ae, pr = cfg.airframe, cfg.aero, cfg.propulsion
    cmq = ae.cm_q if cfg.pitch_damping else 0.0
    k = 1.0 / (math.pi * ae.oswald_e * af.aspect_ratio)
    power_ftlbf_s = pr.max_power_w * pr.propeller_efficiency / (LBF * FT)
    q = "velocities/q-aero-rad_sec" if six_dof else "velocities/q-rad_sec"
    throttle = "fcs/throttle-cmd-norm" if six_dof else "rlpilot/throttle"
    cl = f"""<sum><value>{ae.cl0!r}</value>
            <product><value>{ae.cl_alpha!r}</value><property>aero/alpha-rad</property></product>
            <product><value>{ae.cl_q!r}</value><property>{q}</property><property>aero/ci2vel</property></product>
            <product><value>{ae.cl_de!r}</value><property>fcs/elevator-pos-rad</property></product></sum>"""
    ixz = af.ixz_kg_m2 / SLUG_FT2 if six_dof else 0
    mass_attr = ' negated_crossproduct_inertia="false"' if six_dof else ""
    pitch_frame = ' frame="STABILITY"' if six_dof else ""
    who = "rlpilot.sim.sixdof.seed_xml" if six_dof else "rlpilot tools/jsbsim_compare.py"
    return f"""<?xml version="1.0"?>
<fdm_config name="seed" version="2.0" release="ALPHA">
  <fileheader><author>{who}</author><description>the seed thesis' aircraft</description></fileheader>
{flat_planet_xml(cfg) if planet == "flat" else ""}  <metrics>
    <wingarea unit="M2">{af.wing_area_m2!r}</wingarea>
    <wingspan unit="M">{af.span_m!r}</wingspan>
    <chord unit="M">{af.mac_m!r}</chord>
    <location name="AERORP" unit="M"><x>0</x><y>0</y><z>0</z></location>
    <location name="EYEPOINT" unit="M"><x>0</x><y>0</y><z>0</z></location>
    <location name="VRP" unit="M"><x>0</x><y>0</y><z>0</z></location>
  </metrics>
  <mass_balance{mass_attr}>
    <ixx unit="SLUG*FT2">{af.ixx_kg_m2 / SLUG_FT2!r}</ixx>
    <iyy unit="SLUG*FT2">{af.iyy_kg_m2 / SLUG_FT2!r}</iyy>
    <izz unit="SLUG*FT2">{af.izz_kg_m2 / SLUG_FT2!r}</izz>
    <ixz unit="SLUG*FT2">{ixz!r}</ixz>
    <emptywt unit="KG">{af.mass_kg!r}</emptywt>
    <location name="CG" unit="M"><x>0</x><y>0</y><z>0</z></location>
  </mass_balance>
  <ground_reactions/>
{_fcs(cfg) if six_dof else ""}  <external_reactions>
    <property>{throttle}</property>
    <force name="thrust" frame="BODY">
      <function><product><property>{throttle}</property><value>{power_ftlbf_s!r}</value>
        <quotient><value>1.0</value><max><property>velocities/vt-fps</property><value>{pr.min_speed_m_s / FT!r}</value></max></quotient>
      </product></function>
      <location unit="M"><x>0</x><y>0</y><z>0</z></location>
      <direction><x>1</x><y>0</y><z>0</z></direction>
    </force>
  </external_reactions>
  <aerodynamics>
    <axis name="LIFT">
      <function name="aero/force/lift"><product><property>aero/qbar-psf</property><property>metrics/Sw-sqft</property>
        {cl}</product></function>
    </axis>
    <axis name="DRAG">
      <function name="aero/force/drag"><product><property>aero/qbar-psf</property><property>metrics/Sw-sqft</property>
        <sum><value>{ae.cd0!r}</value>
          <product><value>{ae.cd_alpha!r}</value><property>aero/alpha-rad</property></product>
          <product><value>{k!r}</value>{cl}{cl}</product>
          <product><value>{ae.cd_de!r}</value><abs><property>fcs/elevator-pos-rad</property></abs></product></sum>
      </product></function>
    </axis>
{_lateral_axes(cfg) if six_dof else ""}    <axis name="PITCH"{pitch_frame}>
      <function name="aero/moment/pitch"><product><property>aero/qbar-psf</property><property>metrics/Sw-sqft</property><property>metrics/cbarw-ft</property>
        <sum><value>{ae.cm0!r}</value>
          <product><value>{ae.cm_alpha!r}</value><property>aero/alpha-rad</property></product>
          <product><value>{cmq!r}</value><property>{q}</property><property>aero/ci2vel</property></product>
          <product><value>{ae.cm_de!r}</value><property>fcs/elevator-pos-rad</property></product></sum>
      </product></function>
    </axis>
  </aerodynamics>
</fdm_config>
"""
