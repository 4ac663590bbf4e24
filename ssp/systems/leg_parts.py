"""The parts the leg systems share (ssp/systems/leg-*/build_system.py, hydroleg.ssp.builder).

Every leg system is the HyQ leg (LegMechanics) driven at hip and knee by a valve and an asymmetric
cylinder coupled by transmission lines, its joint angles measured through one Butterworth filter,
with the supply pressure, return pressure and bulk modulus as system parameters and six power
bonds (per joint: line A, line B, rod).  What differs is the controller in front of the valves,
written in each system's script.  The order in which the scripts call these functions is the
order of the components and connections in the SSD, and each component's connector list is
given here, in the order of the hand-written SSDs these scripts replaced: it is the column order
of a run's CSV.
"""
import math

from hydroleg.fmus.paths import COMPONENTS
from hydroleg.ssp.builder import SystemBuilder
from hydroleg.ssp.reader import read_ssv

JOINTS = ("hip", "knee")
PS, P0 = 16e6, 1e5               # supply and return pressure of the leg's power unit (absolute) [Pa]
BETA_EFF = 8e8                   # effective bulk modulus of the oil in the chambers and hoses [Pa]
Q_START = {"hip": math.radians(30), "knee": math.radians(-60)}   # the start pose [rad] (paper 001)
TS = 0.001                       # sample time of the filter and of every sampled controller [s]
MULTIRATE = 4                    # the multirate master steps filter and joint controllers every 4th step

# Paper 001's proportional valve: 0.1 mm overlap (10 % more on the negative side), solenoid lag
# 1.6 ms, spool stages 10000 rad/s and 231.5 rad/s (37 Hz), 0.7.
PROPORTIONAL_VALVE = {
    "Ka": 0.1, "Kxv": 0.001,                          # amplifier [A/V] and spool [m/A] gains: 1 mm at 10 V
    "T_sol": 0.0016, "Kvf": 10000.0, "omega_mf": 231.5, "zeta_mf": 0.7,
    "xv_max": 0.001, "overlap_pos": 0.0001, "overlap_neg": 0.00011,
    "Kd": 0.000112,                                   # flow coefficient C_d W sqrt(2/rho) [m2/(s Pa^0.5)]
    "dp_lam": 20000.0,
}
# The hip valve of paper 000's rig is a servo valve (its section 2: "servo valve", simplified as a
# proportional link): critically lapped (no overlap, no solenoid lag) with the first- and
# second-order spool dynamics of paper 002's Table 1 (Kvf 427 rad/s, 1319 rad/s, 0.67; the same
# laboratory's servo valve, assumed); gain, flow coefficient, supply and the TLM ports as the
# leg's valve.
SERVO_VALVE = {**PROPORTIONAL_VALVE, "T_sol": 0.0, "Kvf": 427.0, "omega_mf": 1319.0, "zeta_mf": 0.67,
               "overlap_pos": 0.0, "overlap_neg": 0.0}
# The proportional valve's overlap as command voltage, overlap / (Ka Kxv): the dead-band inverse
# of a controller in front of it [V]
DEAD_BAND = {"u_db_pos": PROPORTIONAL_VALVE["overlap_pos"] / (PROPORTIONAL_VALVE["Ka"] * PROPORTIONAL_VALVE["Kxv"]),
             "u_db_neg": PROPORTIONAL_VALVE["overlap_neg"] / (PROPORTIONAL_VALVE["Ka"] * PROPORTIONAL_VALVE["Kxv"])}
NO_DEAD_BAND = {"u_db_pos": 0.0, "u_db_neg": 0.0}    # in front of a critically lapped valve
# Valve and cylinder ends of the transmission lines (TLM): both sides' Zc equal [Pa s/m3]; the
# line replaces the hoses, whose volume is then 0 in the cylinder
LINE = {"tlm": True, "Zc_A": 1e11, "Zc_B": 1e11}
# The cylinders' start pressures [Pa], used only with init_steady = false: chamber B at 8 MPa;
# chamber A with the hip fixed those of leg-position's first version (its equilibrium at the start
# posture), on the support rig the force-free alpha pB_start, alpha = (D_bore^2 - d_rod^2) /
# D_bore^2 the area ratio of the cylinder's 16 mm bore and 10 mm rod (its table's defaults,
# Hoerbiger LB6-1610-0070)
PB_START = 8e6
ALPHA = (0.016 ** 2 - 0.010 ** 2) / 0.016 ** 2
PA_START_FIXED_HIP = {"hip": 5240015.305903876, "knee": 4803583.961888372}
PA_START_RIG = {j: ALPHA * PB_START for j in JOINTS}
STEP = math.radians(20)          # leg-position's reference steps at 0.1 s: hip +20 deg, knee -20 deg [rad]

# The connectors of each part, in the order of the hand-written SSDs (the CSV's columns)
FILTER = ["x1", "x2", "y1", "y2", "dy1", "dy2"]
PID = ["q_ref", "q_meas", "dq_meas", "u", "u_pid", "e", "u_int"]
VALVE = ["u", "pA", "pB", "qA_line", "qB_line", "xv", "qA", "qB", "pA_port", "pB_port"]
CYLINDER = ["qA", "qB", "x_piston", "v_piston", "pA_port", "pB_port", "F_hold", "pA", "pB", "F_piston",
            "F_hydraulic", "F_friction", "F_endstop", "QL", "VA", "VB", "qA_line", "qB_line"]
STEADY = {"pid": ["u_hold"], "valve": ["q_hold", "u_hold"]}    # the steady start's (issue 25)
LEG_INPUTS = ["F_hip", "F_knee"]
LEG_OUTPUTS = ["q_hip", "q_knee", "dq_hip", "dq_knee", "x_hip", "x_knee", "v_hip", "v_knee", "lever_hip",
               "lever_knee", "foot_x", "foot_y", "tau_gravity_hip", "tau_gravity_knee", "E_total"]
RIG_OUTPUTS = ["y_body", "v_body", "F_ground", "F_ground_t", "contact", "penetration", "foot_x_world",
               "foot_y_world"]
HOLD_OUTPUTS = ["F_hold_hip", "F_hold_knee"]

# -- paper 000's support rig ---------------------------------------------------------------------
# components/leg_mechanics/support_rigid.ssv: the rig (20 kg body on the vertical slider) on rigid
# ground, its values in its order
SUPPORT_RIGID = read_ssv(COMPONENTS / "leg_mechanics" / "support_rigid.ssv")
# The foot's depth below the hip in the start pose: the 0.3 m femur and tibia (LegMechanics
# l_femur, l_tibia) at 30 and -60 deg put the foot straight below the hip, 0.5196 m [m]
FOOT_DEPTH = 0.3 * math.cos(Q_START["hip"]) + 0.3 * math.cos(Q_START["hip"] + Q_START["knee"])
# The rig's weight, (m_body + m_femur + m_tibia) g = 23.5 kg x 9.81 m/s2 [N]
WEIGHT = 230.535


def note(name: str) -> str:
    return f"Generated from ssp/systems/{name}/build_system.py by hydroleg.ssp.builder: edit that, not this file."


def builder(name: str, description: str) -> SystemBuilder:
    return SystemBuilder(name, description, note=note(name))


# -- components ----------------------------------------------------------------------------------
def joint_reference(b: SystemBuilder, joint: str, step_height: float = 0.0) -> None:
    """ref_<joint>: the joint angle reference, the start pose plus a step at 0.1 s [rad]."""
    b.component(f"ref_{joint}", "SignalSource",
                {"offset": Q_START[joint], "step_height": step_height, "step_time": 0.1}, connectors=["y"])


def feedback_filter(b: SystemBuilder) -> None:
    """filter: the Butterworth filter of both measured joint angles (x1, y1 the hip's), 30 Hz,
    starting at the start pose; y, dy the filtered angles and rates."""
    b.component("filter", "ButterworthFilter",
                {"Ts": TS, "fc": 30.0, "y1_start": Q_START["hip"], "y2_start": Q_START["knee"]},
                sampled=True, multiplier=MULTIRATE, connectors=FILTER)


def joint_pid(b: SystemBuilder, joint: str, Kp: float, Ki: float, Kd: float, dead_band: dict = DEAD_BAND,
              steady: bool = True) -> None:
    """pid_<joint>: the joint's position PID [V/rad, V/(rad s), V s/rad]; ``steady``: its integrator
    starts at the command valve_<joint>.u_hold that holds the spool there (issue 25)."""
    params = {"Kp": Kp, "Ki": Ki, "Kd": Kd, "Ts": TS, **dead_band}
    if steady:
        params["init_steady"] = True
    b.component(f"pid_{joint}", "PID", params, sampled=True, multiplier=MULTIRATE,
                connectors=PID + (STEADY["pid"] if steady else []))


def valve(b: SystemBuilder, joint: str, spool: dict = PROPORTIONAL_VALVE, steady: bool = True) -> None:
    """valve_<joint>: the joint's valve (``spool``: PROPORTIONAL_VALVE or SERVO_VALVE) at its end of
    the transmission lines; ``steady``: the spool starts at the opening that feeds the cylinder's
    seal leakage cyl_<joint>.QL (issue 25)."""
    params = {**spool, **LINE}
    if steady:
        params["init_steady"] = True
    b.component(f"valve_{joint}", "ServoValve", params, connectors=VALVE + (STEADY["valve"] if steady else []))


def cylinder(b: SystemBuilder, joint: str, pA_start: float) -> None:
    """cyl_<joint>: the joint's asymmetric cylinder at the chamber end of the lines.  Steady start
    (issue 25): pA, pB from the holding force leg.F_hold_<joint> at the start posture, pA + pB =
    ps + p0; pA_start, pB_start are used only with init_steady = false."""
    b.component(f"cyl_{joint}", "AsymmetricCylinder", {
        **LINE, "V_hoseA": 0.0, "V_hoseB": 0.0,        # the lines are the hoses
        "pA_start": pA_start, "pB_start": PB_START,
        "init_steady": True,
    }, connectors=CYLINDER)


def leg(b: SystemBuilder, rig: dict | None = None, body_force: bool = False) -> None:
    """leg: the two-link leg starting in the start pose, its hip fixed (``rig`` None) or on paper
    000's support rig (``rig``: its parameters after the pose); ``body_force``: the input F_body,
    a force on the body (the hoist)."""
    params = {"q_hip_start": Q_START["hip"], "q_knee_start": Q_START["knee"], **(rig or {})}
    inputs = LEG_INPUTS + (["F_body"] if body_force else [])
    outputs = LEG_OUTPUTS + (RIG_OUTPUTS if rig else []) + HOLD_OUTPUTS
    b.component("leg", "LegMechanics", params, connectors=inputs + outputs)


def actuators(b: SystemBuilder, pA_start: dict, hip: dict | None = None, knee: dict | None = None) -> None:
    """Both joints' valves (keyword arguments of valve(): hip=, knee=), then both cylinders
    (pA_start per joint)."""
    for j, kw in (("hip", hip), ("knee", knee)):
        valve(b, j, **(kw or {}))
    for j in JOINTS:
        cylinder(b, j, pA_start[j])


def force_reference(b: SystemBuilder, F0: float) -> None:
    """ref_force: the hip force reference, a constant F0 [N]."""
    b.component("ref_force", "SignalSource", {"offset": F0}, connectors=["y"])


def compensated_force_controller(b: SystemBuilder, model: str, params: dict) -> None:
    """The hip's compensated force loop of paper 000: force_ctrl (``model``: IMC or ImprovedIMC,
    its ``params``) -> vc (VelocityCompensator: adds the flow command of the moving piston, paper
    000's eq. 7) -> flc (FlowCompensator: the valve's flow gain made constant, sqrt(dp_ref / dp);
    no dead-band inverse, the hip's servo valve is critically lapped)."""
    b.component("force_ctrl", model, params, sampled=True,
                connectors=["F_ref", "F_meas", "u", "F_model", "d_hat", "F_ref_eff"])
    b.component("vc", "VelocityCompensator", {"k_v": 1.0}, connectors=["u_in", "v_piston", "u_out", "u_v"])
    b.component("flc", "FlowCompensator", dict(NO_DEAD_BAND),
                connectors=["u_c", "pA", "pB", "u", "gain", "pL", "dp_eff"])


def ground(depth_below_foot: float) -> float:
    """LegMechanics y_ground (from the hip's start height) ``depth_below_foot`` [m] below the foot in
    the start pose (negative: the foot is in the ground)."""
    return -(FOOT_DEPTH + depth_below_foot)


# The foot on the ground at its static penetration W / k_ground
GROUND_AT_REST = -(FOOT_DEPTH - WEIGHT / SUPPORT_RIGID["k_ground"])


# -- wiring --------------------------------------------------------------------------------------
def measure(b: SystemBuilder) -> None:
    """The joint angles into the filter (x1 the hip's, x2 the knee's)."""
    b.connect("leg.q_hip", "filter.x1")
    b.connect("leg.q_knee", "filter.x2")


def pid_inputs(b: SystemBuilder, joint: str) -> None:
    """pid_<joint>: its reference, the filtered angle and rate."""
    i = JOINTS.index(joint) + 1
    b.connect(f"ref_{joint}.y", f"pid_{joint}.q_ref")
    b.connect(f"filter.y{i}", f"pid_{joint}.q_meas")
    b.connect(f"filter.dy{i}", f"pid_{joint}.dq_meas")


def force_loop(b: SystemBuilder, compensated: bool, to: str = "valve_hip.u") -> None:
    """The hip force loop on the cylinder's hydraulic force: force_ctrl's command (``compensated``:
    through vc and flc) to ``to``."""
    b.connect("ref_force.y", "force_ctrl.F_ref")
    b.connect("cyl_hip.F_hydraulic", "force_ctrl.F_meas")
    if not compensated:
        b.connect("force_ctrl.u", to)
        return
    b.connect("force_ctrl.u", "vc.u_in")
    b.connect("leg.v_hip", "vc.v_piston")
    b.connect("vc.u_out", "flc.u_c")
    b.connect("cyl_hip.pA", "flc.pA")
    b.connect("cyl_hip.pB", "flc.pB")
    b.connect("flc.u", to)


def joint(b: SystemBuilder, joint: str, command: str | None = None, steady: str | None = None) -> None:
    """One joint's hydraulics: ``command`` (component.output) to its valve, the transmission
    lines (each connection one end of a line: a delay line), the cylinder on the leg and the
    holding force; ``steady``: the controller whose integrator starts at the valve's holding
    command (the cylinder's seal leakage to the valve, the valve's holding command to it)."""
    valve_, cyl = f"valve_{joint}", f"cyl_{joint}"
    if command:
        b.connect(command, f"{valve_}.u")
    for var in ("qA", "qB", "pA_port", "pB_port"):           # the valve's end of the lines
        b.connect(f"{valve_}.{var}", f"{cyl}.{var}", delay_line=True)
    for var in ("pA", "pB", "qA_line", "qB_line"):           # the chambers' end
        b.connect(f"{cyl}.{var}", f"{valve_}.{var}", delay_line=True)
    b.connect(f"leg.x_{joint}", f"{cyl}.x_piston")
    b.connect(f"leg.v_{joint}", f"{cyl}.v_piston")
    b.connect(f"{cyl}.F_piston", f"leg.F_{joint}")
    b.connect(f"leg.F_hold_{joint}", f"{cyl}.F_hold")
    if steady:
        b.connect(f"{cyl}.QL", f"{valve_}.q_hold")
        b.connect(f"{valve_}.u_hold", f"{steady}.u_hold")


# -- the system ----------------------------------------------------------------------------------
def finish(b: SystemBuilder, stop: float, step: float, also_ps_p0: tuple = ()) -> SystemBuilder:
    """The system parameters (``also_ps_p0``: further components whose ps and p0 they set), the
    six power bonds and the default experiment (Gauss-Seidel, ``step`` [s], 0 .. ``stop`` [s])."""
    hydraulic = [f"{part}_{j}" for part in ("valve", "cyl") for j in JOINTS] + list(also_ps_p0)
    b.system_parameter("ps", PS, "Pa", "Supply pressure of the hydraulic power unit (absolute)",
                       binds=[f"{c}.ps" for c in hydraulic])
    b.system_parameter("p0", P0, "Pa", "Return (tank) pressure (absolute)", binds=[f"{c}.p0" for c in hydraulic])
    b.system_parameter("beta_eff", BETA_EFF, "Pa",
                       "Effective bulk modulus of the oil in the cylinder chambers and hoses",
                       binds=[f"cyl_{j}.beta_eff" for j in JOINTS])
    for j in JOINTS:
        valve_, cyl = f"valve_{j}", f"cyl_{j}"
        for port in ("A", "B"):
            # the line's ends: the valve's port pressure and flow, the chamber's pressure and inflow;
            # its delay T_line (0: the communication step) and impedance are the valve's
            b.power_bond(f"{j} line {port}", a=(valve_, f"p{port}_port", f"q{port}"),
                         b=(cyl, f"p{port}", f"q{port}_line"), power="p q", line="tlm", impedance=f"Zc_{port}",
                         delay="T_line")
        b.power_bond(f"{j} rod", a=(cyl, "F_piston", "v_piston"), b=("leg", f"F_{j}", f"v_{j}"), power="F v")
    b.default_experiment(stop=stop, step=step, master="gauss-seidel")
    return b


# -- paper 000's force-controlled rig (leg-support-pid, -imc, -improved-imc) ----------------------
SUPPORT_F0 = 300.0               # hip force reference F0 [N] (sine added by the experiments)
# components/leg_mechanics/support_rigid.ssv (rigid ground, 20 kg body on the slider) with the pose
# of leg-position (hip 30 deg, knee -60 deg: the foot straight below the hip, 0.5196 m) and the
# foot on the ground at its static penetration W / k_ground (y_ground from the hip's start height)
SUPPORT_RIG = {**SUPPORT_RIGID, "y_ground": GROUND_AT_REST}


def force_controlled_rig(name: str, description: str, hip_controller, compensated: bool,
                         also_ps_p0: tuple = ()) -> SystemBuilder:
    """The rig with the hip's force controlled by ``hip_controller(b)`` (it adds the controller's
    components; ``compensated``: through the flow and velocity compensators) and the knee holding
    its angle by PID through the Butterworth filter."""
    b = builder(name, description)
    force_reference(b, SUPPORT_F0)
    joint_reference(b, "knee")                # hold the start pose
    feedback_filter(b)
    # the knee PID [V/rad, V/(rad s), V s/rad] with the dead-band inverse of its valve's overlap;
    # steady start (issue 25): the integrator at the command valve_knee.u_hold
    joint_pid(b, "knee", Kp=3.3, Ki=2.0, Kd=0.0)
    hip_controller(b)
    # the hip's servo valve starts centred; the knee's proportional valve at its holding opening
    actuators(b, PA_START_RIG, hip={"spool": SERVO_VALVE, "steady": False})
    leg(b, rig=SUPPORT_RIG)
    measure(b)
    pid_inputs(b, "knee")
    joint(b, "hip")
    joint(b, "knee", command="pid_knee.u", steady="pid_knee")
    force_loop(b, compensated=compensated)
    return finish(b, stop=3.0, step=0.00025, also_ps_p0=also_ps_p0)


def multivariable_loop(b: SystemBuilder, ctrl: str) -> None:
    """The fixed-hip leg under one controller ``ctrl`` for both joints (LQR, feedback
    linearisation): the valves centred (no steady start), the leg, and the wiring of the
    references, the filtered angles and rates to ``ctrl`` and of its commands to the valves (its
    pressure or force feedback is the caller's)."""
    actuators(b, PA_START_FIXED_HIP, hip={"steady": False}, knee={"steady": False})
    leg(b)
    measure(b)
    for j in JOINTS:
        joint(b, j)
    for j in JOINTS:
        b.connect(f"ref_{j}.y", f"{ctrl}.q_ref_{j}")
    for i, j in enumerate(JOINTS, 1):
        b.connect(f"filter.y{i}", f"{ctrl}.q_{j}")
    for i, j in enumerate(JOINTS, 1):
        b.connect(f"filter.dy{i}", f"{ctrl}.dq_{j}")
    for j in JOINTS:
        b.connect(f"{ctrl}.u_{j}", f"valve_{j}.u")
