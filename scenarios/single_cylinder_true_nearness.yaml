# yaml-language-server: $schema=../docs/scenario.schema.json
# scenarios/single_cylinder.yaml with the vision block's perception swapped for ground truth
# (components/vision/README.md, "Swapping the front end"): the same world, robot, controller
# and parameters, but the controller steers by the true nearness 1/d of the renderer's distance
# image (nearness_source: true_nearness; or --set vision.nearness_source=true_flow for the ideal
# translational optic flow), scaled onto the EMD map's CAN scale so that n0 keeps its meaning.
# Only the two connections marked below differ from single_cylinder.yaml: the true front ends
# read renderer.distance and dynamics.camera_pose.
name: single_cylinder_true_nearness
description: The single-cylinder run steered by the true nearness instead of the EMD map (g=1, n0=12).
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
    parameters: {gain: 1.0, threshold: 12.0, nearness_source: true_nearness}
connections:
  - {from: walknet.joint_targets, to: dynamics.joint_targets}
  - {from: dynamics.joint_angles, to: walknet.joint_angles}
  - {from: dynamics.foot_contacts, to: walknet.foot_contacts}
  - {from: dynamics.body_velocity, to: walknet.body_velocity}   # yaw-rate feedback (IMU)
  - {from: dynamics.camera_pose, to: renderer.camera_pose}
  - {from: renderer.image, to: vision.image}
  - {from: dynamics.body_pose, to: vision.body_pose}
  - {from: renderer.distance, to: vision.distance}          # the true front ends only
  - {from: dynamics.camera_pose, to: vision.camera_pose}    # the true front ends only
  # one camera frame of latency from image to motor command, as on the robot
  - {from: vision.command, to: walknet.command, delay: 0.05}
robot:
  body_pose: dynamics.body_pose
  camera_pose: dynamics.camera_pose
  contact: dynamics.collision
  overlap: dynamics.obstacle_overlap   # how deep a robot link is inside an obstacle [m]
  stop_on_goal: true
  stop_on_collision: true
