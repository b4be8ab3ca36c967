# yaml-language-server: $schema=../docs/scenario.schema.json
# The paper's natural cluttered scene (Meyer et al. 2016, Fig. 3F), as a stand-in: the paper used
# laser scans of a real forest (its ref. [22]), which are not available here. Instead 86 irregular
# tree trunks (scenarios/forest/trunks.obj, written by scenarios/make_forest.py, seed 2026):
# vertical, radius 0.15-0.6 m (log-uniform, varying smoothly with height and angle, with a root
# flare), 9-11 m high, leaning by at most 1.5 deg, at least 2 m apart (the forest is passable),
# in a 68 x 28 m patch around S and G. S (-24.415, 0) and G (24.415, 0): |SG| = 48.83 m, the
# paper's distance; no trunk within 2.5 m of either. The straight S -> G line passes within the
# collision margin of 4 trunks (at x = -18.8, -11.9, 4.0, 18.6 m), so the robot has to avoid
# trunks to reach G. Regenerate: .venv/bin/python scenarios/make_forest.py
#
# Boundary: no room. Without a room the renderer draws a ground plane out to 1000 m under a plain
# sky (renderer.sky_intensity), and the ground is untextured here as in the other paper scenes,
# both the same mid-grey (0.5): the forest ends ~10 m beyond S and G and ~14 m either side of
# the S-G line, and past its edge there is no texture and no visible horizon (like a forest in
# fog). Nothing stops the robot from walking out of the patch; stop_time ends such a run.
# Ground: flat, z = 0. The dynamics' ground is a plane (a box top face), so uneven forest floor
# is not supported here: a terrain mesh would be an obstacle (touching it with a foot is a
# collision), not walked on.
# Bark: the trunks carry their own texture (meshes[0].texture): the world's Perlin noise at the
# same 2 cells/m across, with lattice cells 4 times longer vertically (vertical_stretch: 4), a
# vertical grain; see components/world/model.py MeshTexture and components/renderer/scene.py.
#
# Your own forest (e.g. a laser scan as OBJ/PLY/STL/GLB): put the file next to this one and point
# meshes[0].path at it (relative to this file). Units metres, z up, the ground at z = 0 (use
# position [x, y, z] to shift it, yaw [deg] to turn it about z, scale to convert units, e.g.
# 0.01 for centimetres). Set start.position (the robot's body centre, [x, y] in m) and start.yaw
# (deg, 0 = facing +x) on free ground at least ~2 m from any trunk, and goal.position; the camera
# coming within collision_margin of any mesh vertex (horizontal distance, at any height) is a
# collision, so drop ground and canopy points from a scan: only obstacles belong in the mesh,
# with vertices no more than ~0.2 m apart in plan view (the metrics measure to vertices; DART
# collides with the triangles). Give it its own texture (meshes[0].texture) or drop that key for the world's.
# Then check with: .venv/bin/hector validate scenarios/forest.yaml
name: forest
description: HECTOR walks 48.83 m through a stand-in forest of irregular trunks (g = 1, n0 = 12).
seed: 0
base_step: 0.01
stop_time: 1200
step_timeout: 30
startup_timeout: 120
world:
  meshes:
    - path: forest/trunks.obj
      name: trunks
      texture: {frequency: 2.0, octaves: 4, seed: 11, vertical_stretch: 4.0}
  texture: {frequency: 2.0, octaves: 4, seed: 7}
  ground: {texture: false}   # as in the paper's other scenes: a textured floor swamps CAN
  start: {position: [-24.415, 0], yaw: 0}
  goal: {position: [24.415, 0], radius: 0.5}
  collision_margin: 0.5
components:
  dynamics: {component: dynamics}
  walknet: {component: walknet}
  renderer:
    component: renderer
    parameters: {sky_intensity: 0.5}   # the untextured ground's grey: no horizon line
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
  exclude: [renderer.distance]   # ground truth not needed here; keeps a long run smaller
