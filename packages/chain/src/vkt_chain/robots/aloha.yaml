name: aloha
description: The two ViperX 300s arms of ALOHA, the MJCF shipped in gym_aloha's assets (cube transfer scene).
model: gym_aloha:assets/bimanual_viperx_transfer_cube.xml
root_bodies: [vx300s_left, vx300s_right]
bases: [vx300s_left, vx300s_right]
end_effectors: [vx300s_left/gripper_link, vx300s_right/gripper_link]
tips: [vx300s_left/left_fingertip, vx300s_left/right_fingertip, vx300s_right/left_fingertip, vx300s_right/right_fingertip]
extra_frames:  # finger link origins sit at the finger roots; the fingers reach about 4 cm further along x
  vx300s_left/left_fingertip: {parent: vx300s_left/left_finger_link, offset: [0.04, 0.0, 0.0]}
  vx300s_left/right_fingertip: {parent: vx300s_left/right_finger_link, offset: [0.04, 0.0, 0.0]}
  vx300s_right/left_fingertip: {parent: vx300s_right/left_finger_link, offset: [0.04, 0.0, 0.0]}
  vx300s_right/right_fingertip: {parent: vx300s_right/right_finger_link, offset: [0.04, 0.0, 0.0]}
home: {vx300s_left/shoulder: -0.6, vx300s_left/elbow: 0.6, vx300s_left/wrist_angle: 0.4,
       vx300s_right/shoulder: -0.6, vx300s_right/elbow: 0.6, vx300s_right/wrist_angle: 0.4,
       vx300s_left/left_finger: 0.03, vx300s_left/right_finger: -0.03,
       vx300s_right/left_finger: 0.03, vx300s_right/right_finger: -0.03}
gallery: {camera: angle, width: 320, height: 240}
