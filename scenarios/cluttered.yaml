# yaml-language-server: $schema=../docs/scenario.schema.json
# The paper's artificial cluttered environment (Meyer et al. 2016, Fig. 3E): a 25 x 25 x 10 m box
# with 30 Perlin-textured cylinders (h = 10 m, r uniform in [0.25, 1] m) at random positions
# (seeded: the same layout for every start), the optical axis parallel to x at the start.
# Starts S1..S3 at (-10, 7.5), (-10, 0), (-10, -7.5), goal at (10, 0): |SG| = 21.36, 20, 21.36 m.
# S2 is the default; the others: --set "world.start.position=[-10, 7.5]" (or -7.5).
name: cluttered
description: HECTOR crosses a room with 30 random cylinders (g = 1, n0 = 12).
seed: 0
base_step: 0.01
stop_time: 600
step_timeout: 30
startup_timeout: 120
world:
  room: {size: [25, 25, 10], center: [0, 0]}
  random_cylinders:
    count: 30
    radius: [0.25, 1.0]
    height: 10.0
    seed: 1
    clear_radius: 1.5
    keep_clear: [[-10, 7.5], [-10, 0], [-10, -7.5], [10, 0]]
  texture: {frequency: 2.0, octaves: 4, seed: 7}
  # the paper's Panda3D mapping (scale = 0.05: ~20 noise cells across each wall and around and
  # along each cylinder, whatever its size) instead of 2 cells/m everywhere; default: world
  # texture: {frequency: 2.0, octaves: 4, seed: 7, mapping: per_object, cells_per_object: 20}
  ground: {texture: false}
  start: {position: [-10, 0], yaw: 0}
  goal: {position: [10, 0], radius: 0.5}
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
record:
  exclude: [renderer.distance]   # ground truth not needed here; keeps a 10-minute run smaller
