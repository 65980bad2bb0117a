name: kuka_iiwa_wsg50
description: KUKA LBR iiwa 14 R820 (pybullet_data's kuka_iiwa/model.urdf) with a WSG50 parallel gripper built from primitives; composed by vkt_envs.kuka.robot.compose_urdf.
model: iiwa_wsg50.urdf
bases: [lbr_iiwa_link_0]
end_effectors: [wsg50_base]
tips: [wsg50_left_tip, wsg50_right_tip]
extra_frames:  # the finger links' origins sit at the finger roots on the WSG50 body; the pads end 7 cm further
  wsg50_left_tip: {parent: wsg50_finger_left, offset: [0.0, 0.006, 0.07]}
  wsg50_right_tip: {parent: wsg50_finger_right, offset: [0.0, -0.006, 0.07]}
home: {lbr_iiwa_joint_2: 0.5, lbr_iiwa_joint_4: -1.5, lbr_iiwa_joint_6: 1.1, wsg50_finger_left_joint: 0.04, wsg50_finger_right_joint: 0.04}
gallery: {eye: [1.3, 1.0, 1.0], target: [0.2, 0.0, 0.5], fovy: 50, width: 320, height: 240}
