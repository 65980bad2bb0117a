name: panda
description: Franka Emika Panda with its parallel gripper (Calvin's robot), the URDF shipped in pybullet_data.
model: pybullet_data:franka_panda/panda.urdf
bases: [panda_link0]
end_effectors: [panda_hand]
tips: [panda_leftfinger_tip, panda_rightfinger_tip]
extra_frames:  # the finger links' origins sit at the finger roots; the pads end 4.5 cm further along z
  panda_leftfinger_tip: {parent: panda_leftfinger, offset: [0.0, 0.0, 0.045]}
  panda_rightfinger_tip: {parent: panda_rightfinger, offset: [0.0, 0.0, 0.045]}
home: {panda_joint2: -0.4, panda_joint4: -2.2, panda_joint6: 1.9, panda_joint7: 0.8,
       panda_finger_joint1: 0.03, panda_finger_joint2: 0.03}
gallery: {eye: [1.1, 0.9, 0.9], target: [0.2, 0.0, 0.35], fovy: 50, width: 320, height: 240}
