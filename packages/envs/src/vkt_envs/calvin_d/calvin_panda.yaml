name: calvin_panda
description: >-
  CALVIN's Franka Panda with its longer fingers, the URDF that calvin_env ships in its repository (calvin_env's data
  folder sits beside its package, so calvin_env must be installed from its repository: docs/calvin.md).
model: calvin_env:../data/franka_panda/panda_longer_finger.urdf
bases: [panda_link0]
end_effectors: [panda_hand]
tips: [finger_left_tip, finger_right_tip]
# CALVIN D's initial arm posture (conf/scene/calvin_scene_D.yaml), the gripper open
home: {panda_joint1: -1.21779206, panda_joint2: 1.03987646, panda_joint3: 2.11978261, panda_joint4: -2.34205014,
       panda_joint5: -0.87015947, panda_joint6: 1.64119353, panda_joint7: 0.55344866,
       panda_finger_joint1: 0.04, panda_finger_joint2: 0.04}
# from the side CALVIN's static camera looks from (conf/cameras/cameras/static.yaml: its direction and up vector),
# nearer and wider so that the whole arm is in view: the static camera itself sees the gripper and the forearm
# only, the base and the shoulder stand left of its image (docs/calvin.md)
gallery: {eye: [1.504, -0.961, 1.373], target: [0.2, 0.0, 0.4],
          up: [0.4041403970338857, 0.22629790978217404, 0.8862616969685161], fovy: 45, width: 320, height: 240}
# CALVIN's static camera (conf/cameras/cameras/static.yaml) in the robot's base frame: its look_from and look_at
# less CALVIN D's robot_base_position [-0.34, -0.46, 0.24] (the base is not rotated)
cameras:
  static: {eye: [3.211459, -1.706602, 2.31516], target: [0.313758, 0.429767, 0.152],
           up: [0.4041403970338857, 0.22629790978217404, 0.8862616969685161], fovy: 10, width: 200, height: 200}
