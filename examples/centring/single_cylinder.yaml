# yaml-language-server: $schema=../../docs/scenario.schema.json
# scenarios/single_cylinder.yaml with the vision block swapped for the centring controller of
# docs/writing-a-component.md (examples/centring/centring.py); everything else is the same.
# Run from the repository root: PYTHONPATH=. hector run examples/centring/single_cylinder.yaml
name: single_cylinder_centring
description: HECTOR walks from S to G around one cylinder, steered by optic-flow balance.
seed: 0
base_step: 0.01
stop_time: 240
step_timeout: 30
startup_timeout: 120
world:
  room: {size: [14, 14, 10], center: [0, 0]}
  cylinders:
    - {center: [0, 0], radius: 1.0, height: 10.0, name: cylinder}
  texture: {frequency: 2.0, octaves: 4, seed: 7}
  ground: {texture: false}   # the paper textures walls and objects; a textured floor swamps CAN
  start: {position: [-5, 0], yaw: 0}
  goal: {position: [5, 0], radius: 0.5}
  collision_margin: 0.5
components:
  dynamics: {component: dynamics}
  walknet: {component: walknet}
  renderer: {component: renderer}
  vision:                      # the slot keeps its name: the connections stay as they are
    class: examples.centring.centring:Centring
connections:
  - {from: walknet.joint_targets, to: dynamics.joint_targets}
  - {from: dynamics.joint_angles, to: walknet.joint_angles}
  - {from: dynamics.foot_contacts, to: walknet.foot_contacts}
  - {from: dynamics.body_velocity, to: walknet.body_velocity}   # yaw-rate feedback (IMU)
  - {from: dynamics.camera_pose, to: renderer.camera_pose}
  - {from: renderer.image, to: vision.image}
  - {from: dynamics.body_pose, to: vision.body_pose}
  # one camera frame of latency from image to motor command, as on the robot
  - {from: vision.command, to: walknet.command, delay: 0.05}
robot:
  body_pose: dynamics.body_pose
  camera_pose: dynamics.camera_pose
  contact: dynamics.collision
  overlap: dynamics.obstacle_overlap   # how deep a robot link is inside an obstacle [m]
  stop_on_goal: true
  stop_on_collision: true
