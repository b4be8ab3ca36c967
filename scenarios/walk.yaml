# yaml-language-server: $schema=../docs/scenario.schema.json
# Dynamics and Walknet as separate processes with a scripted walking command (no vision):
# 20 s straight at 0.2 m/s, then 10 s turning on the spot at 0.2 rad/s.
name: walk
description: HECTOR walks straight, then turns on the spot (fixed command schedule).
seed: 0
base_step: 0.01
stop_time: 30
step_timeout: 30
world:
  start: {position: [0, 0], yaw: 0}
components:
  dynamics: {component: dynamics}
  walknet: {component: walknet}
  command:
    component: schedule
    parameters:
      times: [0.0, 20.0]
      values: [[0.2, 0.0], [0.0, 0.2]]
connections:
  - {from: command.value, to: walknet.command}
  - {from: walknet.joint_targets, to: dynamics.joint_targets}
  - {from: dynamics.joint_angles, to: walknet.joint_angles}
  - {from: dynamics.foot_contacts, to: walknet.foot_contacts}
  - {from: dynamics.body_velocity, to: walknet.body_velocity}   # yaw-rate feedback (IMU)
robot:
  body_pose: dynamics.body_pose
