# yaml-language-server: $schema=../docs/scenario.schema.json
# The standing robot's head-stabilised camera in the single-cylinder room: dynamics feeds the
# renderer over the bus; the recording holds the 400 x 400 fisheye frames (foxglove.RawImage,
# mono16 10-bit green channel) and the per-pixel distance image. Open it in Foxglove.
name: camera
description: Standing HECTOR looks at the textured cylinder (dynamics -> renderer).
seed: 0
base_step: 0.01
stop_time: 2
step_timeout: 30
world:
  room: {size: [14, 14, 10], center: [0, 0]}
  cylinders:
    - {center: [0, 0], radius: 1.0, height: 10.0, name: cylinder}
  texture: {frequency: 2.0, octaves: 4, seed: 7}
  ground: {texture: false}
  start: {position: [-5, 0], yaw: 0}
components:
  dynamics: {component: dynamics}
  renderer: {component: renderer}
connections:
  - {from: dynamics.camera_pose, to: renderer.camera_pose}
robot:
  body_pose: dynamics.body_pose
  camera_pose: dynamics.camera_pose
