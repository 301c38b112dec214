# Wrist-singularity arc of Sec. III-A, Fig. 7 (Boschi et al., RA-L 2026).
#
# O6 moves on an arc of radius d6 = 0.0996 m about O5, subtending 2*pi/3, so that q5 goes from
# pi/3 to -pi/3 with every other joint still; the exact wrist singularity q5 = 0 (point C,
# Fig. 7(b)) lies halfway.
#
# Left open by the paper, chosen here:
# - the start configuration: q0 = [0, -pi/2, pi/2, -pi/2, pi/3, pi/4] rad (upper arm vertical,
#   forearm horizontal; q6 = pi/4 rather than 0 so that the arbitrary q6 a solver without a
#   4-bar step picks at q5 = 0 -- atan2 of rounding noise, 0 or pi -- is visibly not the path's). It is far from the other singularities: P1 = s3 = 1 and
#   P3 = -1.157, both constant along the arc; only P2 = s5 goes from 0.866 to -0.866.
#   Its branch (classify) is (i, j, k) = (1, 1, 1).
# - start_pose = fk(ur5e, q0) (the flange, no tool); arc centre = O5 = [-0.4919, -0.1333, 0.5875]
#   (FK position of frame 5), axis = z4 = [-1, 0, 0] (the joint-5 axis), angle -2*pi/3 about it
#   = the change of q5; orientation follows the arc (frame 6 turns with q5).
# - time law and duration: cubic, 2 s at 500 Hz = 1001 samples. The number is odd so that
#   sample 500 (s = 0.5 exactly) lands on q5 = 0, the exact singularity the 4-bar step handles.
description: "Sec. III-A / Fig. 7: O6 on an arc of radius d6 about O5, q5 from pi/3 to -pi/3"
robot: ur5e
fc: 500
start: {indices: [1, 1, 1]}
start_pose:
  position: [-0.4919, -0.1831, 0.6737561302169301]
  orientation:
    matrix:
      - [0.7071067811865475, 0.7071067811865476, 0.0]
      - [-0.6123724356957946, 0.6123724356957945, -0.5]
      - [-0.3535533905932738, 0.35355339059327384, 0.8660254037844386]
segments:
  - arc:
      centre: [-0.4919, -0.1333, 0.5875]
      axis: [-1.0, 0.0, 0.0]
      angle: -2*pi/3
      duration: 2.0
      law: cubic
      orientation: follow
