# Peg-in-Hole task across a wrist singularity, Sec. IV-A, Fig. 10-11 (Boschi et al., RA-L 2026).
#
# The pin tip (the TCP) goes on a straight line from A1 to C1 in 5 s with a cubic time law (zero
# end velocities), orientation constant R06 = Rx(pi/2) Rz(-pi/2); the pin tip is 0.051 m from O6
# along z6. 2501 samples at 500 Hz (the paper's step count, Table II).
#
# Left open by the paper, chosen here: nothing of substance. R06 is written as the exact matrix
# (the 6e-17 entries of the floating-point product set to 0). The positions are of the pin tip,
# so the tool offset below must be used when solving (the CSV twin says so in a comment).
description: "Sec. IV-A: Peg-in-Hole, pin tip A1 -> C1 in 5 s across a wrist singularity"
robot: ur5e
fc: 500
tool: {xyz: [0.0, 0.0, 0.051]}
start: {indices: [1, -1, 1]}
start_pose:
  position: [-0.290, 0.204, 0.040]
  orientation:
    matrix:
      - [0.0, 1.0, 0.0]
      - [0.0, 0.0, -1.0]
      - [-1.0, 0.0, 0.0]
segments:
  - line:
      to: [-0.290, -0.344, 0.040]
      duration: 5.0
      law: cubic
