name: kuka_iiwa
description: KUKA LBR iiwa 14 R820 (the paper's real robot), the URDF shipped in pybullet_data; the flange ends the chain.
model: pybullet_data:kuka_iiwa/model.urdf
bases: [lbr_iiwa_link_0]
end_effectors: [lbr_iiwa_flange]
tips: [lbr_iiwa_flange]
extra_frames:  # the tool flange, 4.5 cm along link 7's z axis
  lbr_iiwa_flange: {parent: lbr_iiwa_link_7, offset: [0.0, 0.0, 0.045]}
home: {lbr_iiwa_joint_2: 0.6, lbr_iiwa_joint_4: -1.4, lbr_iiwa_joint_6: 0.9}
gallery: {eye: [1.3, 1.0, 1.0], target: [0.2, 0.0, 0.5], fovy: 50, width: 320, height: 240}
