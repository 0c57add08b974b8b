# Franka Emika Panda parallel-jaw hand. Collision meshes, finger joint origins and limits as in
# pybullet_data/franka_panda/panda.urdf (prismatic 0..0.04 m per finger, fingers at z = 0.0584 m).
name: panda
description: Franka Emika Panda parallel-jaw gripper (pybullet_data franka_panda collision meshes)
root: panda_hand
links:
  - name: panda_hand
    collision:
      - {type: mesh, path: "pybullet_data://franka_panda/meshes/collision/hand.obj"}
  - name: panda_leftfinger
    collision:
      - {type: mesh, path: "pybullet_data://franka_panda/meshes/collision/finger.obj"}
  - name: panda_rightfinger
    collision:
      - type: mesh
        path: "pybullet_data://franka_panda/meshes/collision/finger.obj"
        origin: {xyz: [0, 0, 0], rpy: [0, 0, 3.141592653589793]}
joints:
  - name: panda_finger_joint1
    type: prismatic
    parent: panda_hand
    child: panda_leftfinger
    origin: {xyz: [0, 0, 0.0584]}
    axis: [0, 1, 0]
    limits: [0.0, 0.04]
  - name: panda_finger_joint2
    type: prismatic
    parent: panda_hand
    child: panda_rightfinger
    origin: {xyz: [0, 0, 0.0584]}
    axis: [0, -1, 0]
    limits: [0.0, 0.04]
# GCP at the centre of the finger pads (0.1034 m from the hand frame, Franka's documented TCP); the
# fingers close along the GCP Y axis. X, Y, Z of the GCP frame are those of panda_hand.
gcp:
  link: panda_hand
  origin: {xyz: [0, 0, 0.1034]}
fingers:
  - name: left
    joints: [panda_finger_joint1]
    rates: [1.0]
    open: [0.04]
    closed: [0.0]
    links: [panda_leftfinger]
    contact_links: [panda_leftfinger]
  - name: right
    joints: [panda_finger_joint2]
    rates: [1.0]
    open: [0.04]
    closed: [0.0]
    links: [panda_rightfinger]
    contact_links: [panda_rightfinger]
# The flat inner faces of the finger tips (finger.obj: plane y = 0, x in +-8.7 mm, z in 36..54 mm).
pads:
  - {link: panda_leftfinger, center: [0, 0, 0.045], normal: [0, -1, 0], u_axis: [1, 0, 0], size: [0.0174, 0.018]}
  - {link: panda_rightfinger, center: [0, 0, 0.045], normal: [0, 1, 0], u_axis: [-1, 0, 0], size: [0.0174, 0.018]}
