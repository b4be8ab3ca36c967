# yaml-language-server: $schema=../docs/scenario.schema.json
# The paper's parameter-optimisation scene (Meyer et al. 2016, Fig. 3B-D): a 14 x 14 x 10 m box
# with one Perlin-textured cylinder (r = 1 m, h = 10 m) at the centre; the robot starts in front
# of it facing the goal behind it, |SG| = 10 m. Collision: the camera within 1.5 m of the
# cylinder's centre (collision_margin 0.5 m from its surface) or any physical contact.
name: single_cylinder
description: HECTOR walks from S to G around one cylinder, steered by EMD nearness (g=1, n0=12).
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
  vision:
    component: vision
    parameters: {gain: 1.0, threshold: 12.0}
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
