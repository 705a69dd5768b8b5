# Hydraulic Shoulder: the robot's numbers, the one place where they live.
#
# Every entry is {value, unit, source}. The loader (shoulder_description.load_parameters)
# checks each unit against the one it expects and converts degrees to radians.
# Sources:
#   "reference"  : ../shared/reference/hydraulic-shoulder.md (geometry from Taghirad's HSM code)
#   "seed"       : Sadjadian & Taghirad, "Impedance Control of the Hydraulic Shoulder"
#   "assumption" : our own default, no published source; override with your own YAML file.
#
# Frames (seed section III): base frame {A} at the rotation centre C, z0 normal to the plane of
# the actuator base points, x0 along the bisector of angle A1-C-A4. Orientation R = Rz Ry Rx,
# generalized coordinates theta = (theta_x, theta_y, theta_z).
schema_version: 1

geometry:
  base_radius:               # l_b: distance of each actuator base point A_i from C
    value: 0.20
    unit: m
    source: reference (Taghirad HSM code, l_b)
  base_half_angle:           # alpha: half-angle of the base points about the x0 axis
    value: 30.0
    unit: deg
    source: reference (Taghirad HSM code, alpha)
  attachment_half_distance:  # l_d: half the distance P1-P2
    value: 0.05
    unit: m
    source: reference (Taghirad HSM code, l_d)
  attachment_offset:         # l_k: offset of P1, P2 below P along the body z axis
    value: 0.01
    unit: m
    source: reference (Taghirad HSM code, l_k)
  passive_limb_length:       # |CP|: C to the platform centre P along the body z axis (2 l_p)
    value: 0.50
    unit: m
    source: reference (Taghirad HSM code, 2*l_p)

body:                        # moving body: platform plus the arm it carries, rigid, rotating about C
  mass:
    value: 4.0
    unit: kg
    source: assumption
  com_height:                # centre of mass on the body z axis, distance from C
    value: 0.30
    unit: m
    source: assumption
  inertia_com:               # inertia about the centre of mass, body axes
    value: [[0.05, 0.0, 0.0],
            [0.0, 0.05, 0.0],
            [0.0, 0.0, 0.02]]
    unit: kg*m^2
    source: assumption

gravity:                     # in the base frame (platform above the base)
  value: [0.0, 0.0, -9.81]
  unit: m/s^2
  source: assumption

actuators:
  force_limits:              # [min, max] force each actuator can apply
    value: [-1500.0, 1500.0]
    unit: N
    source: assumption
  length_limits:             # [min, max] stroke, end stops
    value: [0.36, 0.67]
    unit: m
    source: assumption
  force_bandwidth:           # first-order force loop bandwidth (time constant 1/(2 pi f))
    value: 50.0
    unit: Hz
    source: "assumption (McGill report: torque-control bandwidth over 50 Hz)"
  # The safe state, "valves centred": both chambers of each cylinder are closed, and the
  # trapped oil holds the actuator at its length like a stiff spring, k = 2 beta_e A^2 / V
  # (each chamber: pressure change beta_e A dx / V; two chambers act together). The plant's
  # hold model and the README's "Safety and faults" section take these numbers.
  piston_area:               # effective piston area A of each chamber (double-rod cylinder)
    value: 3.8e-4
    unit: m^2
    source: "assumption (25 mm bore, 12 mm rod: 1500 N at about 4 MPa load pressure)"
  chamber_volume:            # oil volume V of each chamber at mid-stroke, with its line
    value: 6.9e-5
    unit: m^3
    source: "assumption (A times half the 0.31 m stroke, plus 1.0e-5 m^3 of line)"
  oil_bulk_modulus:          # effective bulk modulus beta_e (oil, hoses, entrained air)
    value: 1.0e+9
    unit: Pa
    source: "assumption (Merritt, Hydraulic Control Systems, 1967: effective 0.7-1.4 GPa)"
  hold_damping:              # viscous damping of a locked actuator (seals, valve leakage)
    value: 5.0e+3
    unit: N*s/m
    source: "assumption (gives the held platform's modes damping ratios of about 0.2-0.8)"

sensors:
  length_noise_rms:          # LVDT
    value: 1.0e-5
    unit: m
    source: assumption
  force_noise_rms:           # Hall-effect force sensor
    value: 2.0
    unit: N
    source: assumption

workspace:
  angle_limits:              # [min, max] of each of theta_x, theta_y, theta_z
    value: [-30.0, 30.0]
    unit: deg
    source: "seed (section II, angles within -pi/6..pi/6)"

plausibility:                # bounds of the input plausibility checks (shoulder_kinematics.plausibility)
  noise_sigmas:              # how many noise sigmas a sample may deviate before it is implausible
    value: 5.0
    unit: '1'
    source: >-
      derivation: the FK residual of 10 um Gaussian LVDT noise is |N(0, sigma^2)| / 2 (four
      lengths, three unknowns, one redundant direction; see plausibility.py); 5 sigma rejects a
      clean sample with probability 5.7e-7 (once per half hour at 1 kHz, and a single rejected
      sample only skips one command)
  estimation_limits:         # [min, max] of each angle the estimator still reports (beyond: impossible)
    value: [-60.0, 60.0]
    unit: deg
    source: >-
      derivation: the closed-form FK needs cos(theta_x) cos(theta_y) > 0 (|angles| < 90 deg);
      within +-60 deg (twice the workspace) dl/domega stays well conditioned (test_params checks
      the inverse condition number over the box); the stroke itself allows more
  torque_margin:             # factor on the actuators' torque capacity for external torques
    value: 1.5
    unit: '1'
    source: >-
      assumption: an external torque the actuators cannot resist (capacity times this margin)
      is not a plausible measurement: the platform would already have left the workspace
