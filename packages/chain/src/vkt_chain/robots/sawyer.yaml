name: sawyer
description: Rethink Sawyer with Meta-World's two-claw gripper, the MJCF shipped in metaworld's assets (reach scene).
model: metaworld:assets/sawyer_xyz/sawyer_reach_v3.xml
root_bodies: [base]
bases: [right_arm_base_link]
end_effectors: [hand]
tips: [rightpad, leftpad]
home: {right_j0: 0.3, right_j1: -0.6, right_j3: 1.6, right_j5: 0.6, r_close: 0.0, l_close: 0.0}  # open: the claws at their MJCF limits
gallery: {camera: corner2, width: 320, height: 240}  # Meta-World mounts its corner cameras upside down
