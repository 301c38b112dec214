# Pick&Place task across a shoulder singularity, Sec. IV-B (Boschi et al., RA-L 2026), with the
# two corrections the printed data need (pick_and_place.yaml is the task as printed). Everything
# else is as in pick_and_place.yaml: three 5 s lines A2 -> B2 -> D2 -> E2, cubic law, approach
# orientation on lines 1 and 3 (reversed on line 1, footnote 5), 3 s ZYZ reorientations between
# lines, every segment sampled inclusively (10505 samples, see pick_and_place.yaml), no tool.
#
# Correction 1: B2 and D2 have x = d4 = 0.1333 m instead of the printed 0.133 m.
#   The central line keeps z6 = -y_base, so O5 = O6 - d6 z6 stays at x = 0.133 while y crosses 0:
#   with x < d4, O5 passes within d4 of the base axis, where eq. (3) has no solution. Solving the
#   printed path with `ik` on all 8 branches: 49 samples (5227-5275, t = 10.454-10.550 s) of the
#   central line are unreachable on EVERY branch. With x = d4, O5 only touches the cylinder of
#   radius d4 (the shoulder singularity P3 = 0 the task is meant to cross): 0 unreachable samples.
#
# Correction 2: the central line's ZYZ angles are written [-pi/2, pi/2, pi/2] instead of the
#   printed [pi/2, -pi/2, -pi/2]. Both are the same rotation ((phi, theta, psi) ~ (phi + pi,
#   -theta, psi + pi)), so the central line is unchanged, but the reorientations interpolate the
#   angles: the printed triple drives theta through 0 (a ZYZ gimbal lock) and the wrist spins.
#   Measured by solving each reorientation on a fixed branch with `ik_branch` and finite
#   differences at 500 Hz (max |dq4/dt|):
#     reorientation 1 on the start branch (-1, 1, 1): printed 1.62 rad/s, corrected 0.69 rad/s;
#     reorientation 2 on the branch after the shoulder crossing (1, 1, 1): printed 4.05 rad/s
#     (above the UR5e's pi rad/s), corrected 0.77 rad/s.
description: "Sec. IV-B: Pick&Place with B2, D2 x = d4 and the central ZYZ angles [-pi/2, pi/2, pi/2]"
robot: ur5e
fc: 500
boundaries: repeated
start: {indices: [-1, 1, 1]}
start_pose:
  position: [0.500, 0.300, 0.700]
  orientation: next
segments:
  - line:
      to: [0.1333, 0.200, 0.563]
      duration: 5.0
      law: cubic
      orientation: {approach: true, reverse: true, roll: 0}
  - reorient: {to: next, duration: 3.0, law: cubic}
  - line:
      to: [0.1333, -0.400, 0.563]
      duration: 5.0
      law: cubic
      orientation: {zyz: [-pi/2, pi/2, pi/2]}
  - reorient: {to: next, duration: 3.0, law: cubic}
  - line:
      to: [-0.200, -0.600, 0.020]
      duration: 5.0
      law: cubic
      orientation: {approach: true, roll: 0}
