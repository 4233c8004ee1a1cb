# The default rover-drake station: the dual-arm robot (always added by build_station), a room, a table in front of
# the robot, an overhead third-person camera and a wrist camera on the right gripper. Tasks append their objects to
# `directives` (see rover_drake.tasks); `scene_directives` holds the fixed scene.
plant_config:
  time_step: 0.005
  discrete_contact_approximation: lagged
control_period: 0.1
ik_time_step: 0.01
scene_directives:
- add_model:
    name: room
    file: package://rover_drake_models/scene/room.sdf
- add_weld:
    parent: world
    child: room::room
- add_model:
    name: table
    file: package://rover_drake_models/scene/table.sdf
- add_weld:
    parent: world
    child: table::table
    X_PC:
      translation: [0.6, 0.0, 0.75]
directives: []
cameras:
  overhead:
    name: overhead
    width: 128
    height: 128
    focal: !FovDegrees {x: 55, y: 55}
    renderer_name: vtk
    X_PB:
      base_frame: world
      translation: [1.0, -0.3, 1.75]
      rotation: !Rpy {deg: [-147.8, 0.0, 75.5]}
  wrist:
    name: wrist
    width: 128
    height: 128
    focal: !FovDegrees {x: 80, y: 80}
    renderer_name: vtk
    clipping_near: 0.01
    z_near: 0.01
    X_PB:
      base_frame: right::gripper
      translation: [0.0, -0.05, 0.055]
      rotation: !Rpy {deg: [-19.0, 0.0, 0.0]}
initial_right_q: [0.11, 0.5489, 1.8948, 0.0013, 0.6981, 1.6793]
initial_left_q: [0.5961, 0.04, 2.2481, 0.0011, 0.8536, 2.1657]
initial_right_gripper_closed: false
initial_left_gripper_closed: false
finger_open: 0.045
finger_closed: 0.0
max_lead_distance: 0.03
max_lead_angle: 0.3
arm_gravity_compensation: true
