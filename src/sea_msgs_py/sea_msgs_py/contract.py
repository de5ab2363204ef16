"""The interface contract of the SEA knee bench.

This module fixes, in one place, every topic name, message type, unit, joint
name, frame id and QoS choice that the nodes of the bench share.  It imports
nothing from ROS, so offline tools (bag analysis, diagnosis) can use the same
names without a ROS installation; :mod:`sea_msgs_py.messages` builds and reads
the messages themselves.

Units are SI throughout (REP 103): N·m, rad, rad/s, Pa, A, V, s.  Torques on
``WrenchStamped`` messages are carried in ``wrench.torque.z`` (the knee axis,
positive = extension, the sign of Winter's knee moment); forces in
``wrench.force``.  Angles are positive in the direction a positive torque
drives them.

Two layers
----------
*Contract topics* carry calibrated physical quantities; every node except the
hardware side speaks only these.

*Raw channels* are the hardware boundary between ``hw_driver`` and the bench:
the amplifier's analog set-point voltage going out, encoder counts and
transducer voltages coming in, one message per direction per control period.
``plant_sim`` speaks them when it plays the hardware; a bridge to a real DAQ
(or another emulator) that speaks them replaces ``plant_sim`` without any
change to the driver.  The driver owns every calibration and limit.
"""

from __future__ import annotations

from dataclasses import dataclass

from sea_msgs_py import datasheet
from sea_msgs_py.params import ParamSpec

# --------------------------------------------------------------------------
# Joints and frames
# --------------------------------------------------------------------------
JOINT_MOTOR = 'motor'
"""Motor shaft (before the gearbox).  Angle rad, velocity rad/s, effort N·m."""
JOINT_ACTUATOR = 'actuator'
"""Vane actuator shaft (spring input side).  Angle rad, velocity rad/s."""
JOINT_OUTPUT = 'output'
"""Output shaft: knee / pendulum (spring output side).  Angle rad from the
hanging position, velocity rad/s."""
JOINT_NAMES = (JOINT_MOTOR, JOINT_ACTUATOR, JOINT_OUTPUT)

FRAME_OUTPUT = 'sea_output'
"""Frame of the output shaft; z along the knee axis."""
FRAME_SPRING = 'sea_spring'
FRAME_LOAD_CELL = 'sea_load_cell'
FRAME_MOTOR = 'sea_motor'

# --------------------------------------------------------------------------
# Contract topics
# --------------------------------------------------------------------------
TOPIC_TORQUE_REFERENCE = '/sea/torque_reference'
TOPIC_MOTOR_COMMAND = '/sea/motor/command'
TOPIC_JOINT_STATES = '/sea/joint_states'
TOPIC_SPRING_WRENCH = '/sea/spring/wrench'
TOPIC_LOAD_CELL_WRENCH = '/sea/load_cell/wrench'
TOPIC_PRESSURE_A = '/sea/pressure/a'
TOPIC_PRESSURE_B = '/sea/pressure/b'
TOPIC_MOTOR_CURRENT = '/sea/motor/current'
TOPIC_DIAGNOSTICS = '/diagnostics'
TOPIC_CLOCK = '/clock'
TOPIC_EXTERNAL_TORQUE = '/sea/external_torque'
TOPIC_GROUND_REACTION = '/sea/ground_reaction'
TOPIC_EXPERIMENT_EVENT = '/sea/experiment/event'
TOPIC_PLANT_TRUTH = '/sea/plant/truth'
TOPIC_PLANT_DESCRIPTION = '/sea/plant/description'
TOPIC_DRIVER_DESCRIPTION = '/sea/driver/description'
TOPIC_CONTROLLER_DESCRIPTION = '/sea/controller/description'

# Raw channels (hardware boundary)
TOPIC_RAW_SENSORS = '/sea/raw/sensors'
TOPIC_RAW_COMMAND = '/sea/raw/command'

SERVICE_DRIVER_RESET = '/sea/driver/reset'


@dataclass(frozen=True)
class TopicSpec:
    """One row of the topic table."""

    name: str
    msg_type: str
    publisher: str
    meaning: str
    units: str


TOPICS: tuple[TopicSpec, ...] = (
    TopicSpec(TOPIC_TORQUE_REFERENCE, 'geometry_msgs/msg/WrenchStamped',
              'sequencer or any user node',
              'desired output (spring) torque in wrench.torque.z', 'N·m'),
    TopicSpec(TOPIC_MOTOR_COMMAND, 'sensor_msgs/msg/JointState',
              'torque_controller',
              "motor torque command: joint 'motor', effort", 'N·m at the motor shaft'),
    TopicSpec(TOPIC_JOINT_STATES, 'sensor_msgs/msg/JointState', 'hw_driver',
              "joints 'motor', 'actuator', 'output': position, velocity; "
              "effort of 'motor' = commanded motor torque after the driver's limits",
              'rad, rad/s, N·m'),
    TopicSpec(TOPIC_SPRING_WRENCH, 'geometry_msgs/msg/WrenchStamped', 'hw_driver',
              'spring torque = measured deflection x stiffness, wrench.torque.z', 'N·m'),
    TopicSpec(TOPIC_LOAD_CELL_WRENCH, 'geometry_msgs/msg/WrenchStamped', 'hw_driver',
              'output torque from the load cell: force x lever arm; '
              'wrench.force.y is the load-cell force', 'N·m, N'),
    TopicSpec(TOPIC_PRESSURE_A, 'sensor_msgs/msg/FluidPressure', 'hw_driver',
              'absolute pressure of line A (the line that a positive pump '
              'rotation pressurises)', 'Pa'),
    TopicSpec(TOPIC_PRESSURE_B, 'sensor_msgs/msg/FluidPressure', 'hw_driver',
              'absolute pressure of line B', 'Pa'),
    TopicSpec(TOPIC_MOTOR_CURRENT, 'sensor_msgs/msg/JointState', 'hw_driver',
              "measured motor current from the amplifier monitor: joint 'motor', effort",
              'A'),
    TopicSpec(TOPIC_DIAGNOSTICS, 'diagnostic_msgs/msg/DiagnosticArray',
              'hw_driver, torque_controller', 'health, state and fault reason, 1 Hz', '-'),
    TopicSpec(TOPIC_CLOCK, 'rosgraph_msgs/msg/Clock', 'plant_sim (lockstep mode)',
              'simulation time, one tick per control period', 's'),
    TopicSpec(TOPIC_EXTERNAL_TORQUE, 'geometry_msgs/msg/WrenchStamped',
              'sequencer (zero_impedance)',
              'external torque applied to the pendulum (the patient), '
              'wrench.torque.z; simulated bench only', 'N·m'),
    TopicSpec(TOPIC_GROUND_REACTION, 'geometry_msgs/msg/WrenchStamped',
              'sequencer (stance on the pendulum)',
              'ground reaction force at the pendulum tip: force.x horizontal, '
              'force.y vertical (eqs. 5.2-5.3); simulated bench only', 'N'),
    TopicSpec(TOPIC_EXPERIMENT_EVENT, 'std_msgs/msg/String', 'sequencer',
              'JSON events: run start (all metadata), segment changes, end and why',
              '-'),
    TopicSpec(TOPIC_PLANT_TRUTH, 'sensor_msgs/msg/JointState', 'plant_sim',
              'true simulated state (names = PLANT_TRUTH_NAMES in position[]); '
              'simulated bench only, for verification', 'SI'),
    TopicSpec(TOPIC_PLANT_DESCRIPTION, 'std_msgs/msg/String', 'plant_sim',
              'JSON: profile, overrides and every plant parameter (latched); '
              'simulated bench only', '-'),
    TopicSpec(TOPIC_DRIVER_DESCRIPTION, 'std_msgs/msg/String', 'hw_driver',
              'JSON: calibration and limits in force (latched)', '-'),
    TopicSpec(TOPIC_CONTROLLER_DESCRIPTION, 'std_msgs/msg/String', 'torque_controller',
              'JSON: law, mode, gains, limits in force (latched, re-sent on change)', '-'),
    TopicSpec(TOPIC_RAW_SENSORS, 'sensor_msgs/msg/JointState',
              'plant_sim or a DAQ bridge',
              'raw inputs, one per control period: name = RAW_SENSOR_CHANNELS, '
              'position[] = raw values', 'counts, V'),
    TopicSpec(TOPIC_RAW_COMMAND, 'sensor_msgs/msg/JointState', 'hw_driver',
              'raw outputs, one per answered raw sample: name = RAW_COMMAND_RECORD_CHANNELS '
              '(hardware reads RAW_COMMAND_CHANNELS), position[] = values; header.stamp = '
              'stamp of the sample it answers; answer_delay_periods = samples that had '
              'arrived after it when the answer went out (realtime; 0 in lockstep)',
              'V, 0/1, periods'),
)
TOPICS_BY_NAME = {t.name: t for t in TOPICS}

# --------------------------------------------------------------------------
# Raw channels
# --------------------------------------------------------------------------
RAW_MOTOR_ENCODER = 'motor_encoder_counts'
"""Incremental motor-shaft encoder, counts (signed, unwrapped)."""
RAW_SPRING_ENCODER = 'spring_encoder_counts'
"""Digital rotation sensor across the spring: deflection in counts."""
RAW_OUTPUT_ENCODER = 'output_encoder_counts'
"""Output (pendulum) shaft encoder, counts from the hanging position."""
RAW_LOAD_CELL = 'load_cell_v'
"""Load-cell amplifier output, V."""
RAW_PRESSURE_A = 'pressure_a_v'
"""Pressure transducer of line A, V."""
RAW_PRESSURE_B = 'pressure_b_v'
"""Pressure transducer of line B, V."""
RAW_CURRENT_MONITOR = 'motor_current_monitor_v'
"""Amplifier's analog current monitor output, V."""
RAW_SENSOR_CHANNELS = (RAW_MOTOR_ENCODER, RAW_SPRING_ENCODER, RAW_OUTPUT_ENCODER,
                       RAW_LOAD_CELL, RAW_PRESSURE_A, RAW_PRESSURE_B,
                       RAW_CURRENT_MONITOR)

RAW_SETPOINT = 'amplifier_setpoint_v'
"""Analog current set point of the amplifier, V (amps = V x amplifier gain)."""
RAW_ENABLE = 'amplifier_enable'
"""Amplifier enable line: 1.0 enabled, 0.0 disabled (output stage off)."""
RAW_COMMAND_CHANNELS = (RAW_SETPOINT, RAW_ENABLE)
RAW_ANSWER_DELAY = 'answer_delay_periods'
"""Extra entry of every ``/sea/raw/command`` the driver sends (hardware ignores it; the
bag keeps it): samples that had arrived after the answered one (the header stamp)
when the answer went out.  0: it acts over the period that starts at the header
stamp (always so in lockstep); d > 0 (realtime, a late answer): from d periods later."""
RAW_COMMAND_RECORD_CHANNELS = (*RAW_COMMAND_CHANNELS, RAW_ANSWER_DELAY)
"""Channels of a ``/sea/raw/command`` as the driver publishes it."""

# Names of the true-state vector published on TOPIC_PLANT_TRUTH (simulation only).
PLANT_TRUTH_NAMES = (
    'motor_current_a', 'pump_angle_rad', 'pump_velocity_rad_s',
    'pressure_a_pa', 'pressure_b_pa', 'actuator_angle_rad', 'actuator_velocity_rad_s',
    'output_angle_rad', 'output_velocity_rad_s', 'spring_torque_nm',
    'load_cell_torque_nm', 'accumulator_pressure_pa', 'actuator_torque_nm',
)

# --------------------------------------------------------------------------
# QoS
# --------------------------------------------------------------------------
QOS_DEPTH_CONTROL = 1000
"""Control-path topics (raw channels, command, measurements, reference, clock)
are RELIABLE / VOLATILE / KEEP_LAST(1000): in lockstep every message counts,
and a recorder that falls behind for a while must not lose any (1000 periods
= 1 s at 1 kHz)."""
QOS_DEPTH_RECORDER = 20000
"""A recorder's subscriptions keep up to 20 000 messages per topic (reader-side
history): bursts (a sequencer publishing its look-ahead) and seconds of lag
on a loaded machine are absorbed without loss."""
QOS_DEPTH_DIAGNOSTICS = 10
"""/diagnostics: RELIABLE / VOLATILE / KEEP_LAST(10), the ROS convention."""
QOS_DEPTH_EVENTS = 50
"""Experiment events and the description topics: RELIABLE / TRANSIENT_LOCAL /
KEEP_LAST(50) so a late subscriber still gets them."""

CONTROL_RATE_HZ_DEFAULT = 1000.0
"""Default control (and raw-sample) rate, Hz: the one source of the control period."""
CONTROL_RATE_SPEC = ParamSpec(
    'control_rate_hz', CONTROL_RATE_HZ_DEFAULT, 'control period rate (one raw sample, one '
    'command per period)', unit='Hz', lower=1.0, upper=20000.0, read_only=True)
"""The ``control_rate_hz`` parameter, as every node that has one declares it."""
LOAD_CELL_LEVER_M = datasheet.LOAD_CELL_LEVER_M
"""Lever arm of the load cell on the pendulum, m (from :mod:`sea_msgs_py.datasheet`)."""
