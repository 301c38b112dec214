# Pick&Place task across a shoulder singularity, Sec. IV-B, Fig. 12-13 (Boschi et al., RA-L 2026),
# AS PRINTED in the paper. See pick_and_place_corrected.yaml for the two corrections it needs.
#
# Three straight lines A2 -> B2 -> D2 -> E2, 5 s each, cubic time law (zero end velocities).
# Lines 1 and 3: z6 along the approach direction, ZYZ [atan2(dy,dx), acos(dz), 0]; for the first
# line the vector is reversed, from B2 to A2 (footnote 5). Central line: ZYZ [pi/2, -pi/2, -pi/2].
# Between lines, 3 s reorientations interpolating the ZYZ angles with the cubic law (from the
# angles of the line before to those of the line after, literally as printed).
#
# Left open by the paper, chosen here:
# - the step count. Sharing the boundary samples gives 3*2500 + 2*1500 + 1 = 10501; the paper
#   reports 10505 (Table II), which is every one of the 5 segments sampled inclusively,
#   3*2501 + 2*1501 = 10505. `boundaries: repeated` does exactly that: each boundary pose appears
#   twice, one control period (2 ms) apart, a zero-motion step that is harmless. The path then
#   lasts 10504 / 500 = 21.008 s.
# - the tool: the paper states no tool offset for this task, so none is given (the positions
#   are of O6, the flange).
# - the start pose is A2 with the orientation of the first line (orientation: next).
description: "Sec. IV-B: Pick&Place A2 -> B2 -> D2 -> E2 across a shoulder singularity (as printed)"
robot: ur5e
fc: 500
boundaries: repeated
start: {indices: [-1, 1, 1]}
start_pose:
  position: [0.500, 0.300, 0.700]
  orientation: next
segments:
  - line:
      to: [0.133, 0.200, 0.563]
      duration: 5.0
      law: cubic
      orientation: {approach: true, reverse: true, roll: 0}
  - reorient: {to: next, duration: 3.0, law: cubic}
  - line:
      to: [0.133, -0.400, 0.563]
      duration: 5.0
      law: cubic
      orientation: {zyz: [pi/2, -pi/2, -pi/2]}
  - reorient: {to: next, duration: 3.0, law: cubic}
  - line:
      to: [-0.200, -0.600, 0.020]
      duration: 5.0
      law: cubic
      orientation: {approach: true, roll: 0}
