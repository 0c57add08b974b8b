# A Barrett BH8-282-like three-finger hand, authored from primitives (metres, radians).
# Palm frame: origin at the wrist mount, Z along the approach direction, the palm surface at z = 0.075.
# Finger 3 is fixed on the +X side; fingers 1 and 2 sit on the -X side and spread symmetrically about
# vertical axes (spread 0 = both opposing finger 3, 90 deg = opposing each other, 180 deg = beside
# finger 3). Each finger has a proximal (70 mm) and a distal (55 mm) phalanx; the flexion joints are
# coupled: the distal joint turns at 1/3 of the proximal rate (joint limits: proximal 0..140 deg, distal
# 0..48 deg). The closing motion ends at proximal 80 deg / distal 26.7 deg, where the fingertips reach the
# palm surface (fingers 1-2 and finger 3 interleave, so they pass each other at spread 0).
name: three_finger
description: Barrett BH8-282-like three-finger hand (two spreading fingers, one fixed, coupled flexion)
root: palm
links:
  - name: palm
    collision:
      - {type: cylinder, radius: 0.06, length: 0.075, origin: {xyz: [0, 0, 0.0375]}}
  - name: f1_knuckle
    collision:
      - {type: box, size: [0.04, 0.026, 0.015], origin: {xyz: [0.012, 0, 0.0075]}}
  - name: f1_proximal
    collision:
      - {type: box, size: [0.018, 0.024, 0.07], origin: {xyz: [0, 0, 0.035]}}
  - name: f1_distal
    collision:
      - {type: box, size: [0.016, 0.022, 0.047], origin: {xyz: [0, 0, 0.0235]}}
      - {type: capsule, radius: 0.008, length: 0.006, origin: {xyz: [0, 0, 0.047], rpy: [1.5707963267948966, 0, 0]}}
  - name: f2_knuckle
    collision:
      - {type: box, size: [0.04, 0.026, 0.015], origin: {xyz: [0.012, 0, 0.0075]}}
  - name: f2_proximal
    collision:
      - {type: box, size: [0.018, 0.024, 0.07], origin: {xyz: [0, 0, 0.035]}}
  - name: f2_distal
    collision:
      - {type: box, size: [0.016, 0.022, 0.047], origin: {xyz: [0, 0, 0.0235]}}
      - {type: capsule, radius: 0.008, length: 0.006, origin: {xyz: [0, 0, 0.047], rpy: [1.5707963267948966, 0, 0]}}
  - name: f3_knuckle
    collision:
      - {type: box, size: [0.04, 0.026, 0.015], origin: {xyz: [-0.008, 0, 0.0075]}}
  - name: f3_proximal
    collision:
      - {type: box, size: [0.018, 0.024, 0.07], origin: {xyz: [0, 0, 0.035]}}
  - name: f3_distal
    collision:
      - {type: box, size: [0.016, 0.022, 0.047], origin: {xyz: [0, 0, 0.0235]}}
      - {type: capsule, radius: 0.008, length: 0.006, origin: {xyz: [0, 0, 0.047], rpy: [1.5707963267948966, 0, 0]}}
joints:
  # finger 1: spread about -Z (turns from -X towards +Y), knuckle points along its local +X
  - {name: f1_spread, type: revolute, parent: palm, child: f1_knuckle,
     origin: {xyz: [-0.035, 0.03, 0.075], rpy: [0, 0, 3.141592653589793]}, axis: [0, 0, -1],
     limits: [0.0, 3.141592653589793]}
  - {name: f1_proximal_joint, type: revolute, parent: f1_knuckle, child: f1_proximal,
     origin: {xyz: [0.03, 0, 0.015]}, axis: [0, -1, 0], limits: [0.0, 2.443460952792061]}
  - {name: f1_distal_joint, type: revolute, parent: f1_proximal, child: f1_distal,
     origin: {xyz: [0, 0, 0.07]}, axis: [0, -1, 0], limits: [0.0, 0.8377580409572781]}
  # finger 2: mirror image of finger 1, its spread mimics finger 1's (symmetric about the XZ plane)
  - {name: f2_spread, type: revolute, parent: palm, child: f2_knuckle,
     origin: {xyz: [-0.035, -0.03, 0.075], rpy: [0, 0, 3.141592653589793]}, axis: [0, 0, 1],
     limits: [0.0, 3.141592653589793], mimic: {joint: f1_spread, multiplier: 1.0, offset: 0.0}}
  - {name: f2_proximal_joint, type: revolute, parent: f2_knuckle, child: f2_proximal,
     origin: {xyz: [0.03, 0, 0.015]}, axis: [0, -1, 0], limits: [0.0, 2.443460952792061]}
  - {name: f2_distal_joint, type: revolute, parent: f2_proximal, child: f2_distal,
     origin: {xyz: [0, 0, 0.07]}, axis: [0, -1, 0], limits: [0.0, 0.8377580409572781]}
  # finger 3: fixed knuckle on the +X side
  - {name: f3_base, type: fixed, parent: palm, child: f3_knuckle, origin: {xyz: [0.035, 0, 0.075]}}
  - {name: f3_proximal_joint, type: revolute, parent: f3_knuckle, child: f3_proximal,
     origin: {xyz: [0.03, 0, 0.015]}, axis: [0, -1, 0], limits: [0.0, 2.443460952792061]}
  - {name: f3_distal_joint, type: revolute, parent: f3_proximal, child: f3_distal,
     origin: {xyz: [0, 0, 0.07]}, axis: [0, -1, 0], limits: [0.0, 0.8377580409572781]}
# GCP on the palm axis, level with the upper half of the proximal phalanges.
gcp:
  link: palm
  origin: {xyz: [0, 0, 0.14]}
preshape: {f1_spread: 0.0}
fingers:
  - {name: f1, joints: [f1_proximal_joint, f1_distal_joint], rates: [1.0, 0.3333333333333333],
     open: [0.0, 0.0], closed: [1.3962634015954636, 0.4654211338651545],
     links: [f1_knuckle, f1_proximal, f1_distal], contact_links: [f1_proximal, f1_distal]}
  - {name: f2, joints: [f2_proximal_joint, f2_distal_joint], rates: [1.0, 0.3333333333333333],
     open: [0.0, 0.0], closed: [1.3962634015954636, 0.4654211338651545],
     links: [f2_knuckle, f2_proximal, f2_distal], contact_links: [f2_proximal, f2_distal]}
  - {name: f3, joints: [f3_proximal_joint, f3_distal_joint], rates: [1.0, 0.3333333333333333],
     open: [0.0, 0.0], closed: [1.3962634015954636, 0.4654211338651545],
     links: [f3_knuckle, f3_proximal, f3_distal], contact_links: [f3_proximal, f3_distal]}
# inner (closing-side) faces of the phalanges: local -X
pads:
  - {link: f1_proximal, center: [-0.009, 0, 0.035], normal: [-1, 0, 0], u_axis: [0, 1, 0], size: [0.024, 0.07]}
  - {link: f1_distal, center: [-0.008, 0, 0.0235], normal: [-1, 0, 0], u_axis: [0, 1, 0], size: [0.022, 0.047]}
  - {link: f2_proximal, center: [-0.009, 0, 0.035], normal: [-1, 0, 0], u_axis: [0, 1, 0], size: [0.024, 0.07]}
  - {link: f2_distal, center: [-0.008, 0, 0.0235], normal: [-1, 0, 0], u_axis: [0, 1, 0], size: [0.022, 0.047]}
  - {link: f3_proximal, center: [-0.009, 0, 0.035], normal: [-1, 0, 0], u_axis: [0, 1, 0], size: [0.024, 0.07]}
  - {link: f3_distal, center: [-0.008, 0, 0.0235], normal: [-1, 0, 0], u_axis: [0, 1, 0], size: [0.022, 0.047]}
