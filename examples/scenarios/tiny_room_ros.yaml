# The bundled tiny ROS map as a world, with one random walker; paths resolve against this
# file's folder. World (0, 0) is the image's lower-left corner (ROS origin [-1.5, -1.0]).
name: tiny_room_ros
map:
  ros_map: ../../dpf_gym/data/ros/tiny_room.yaml
start_cm: [30, 100]
goal_cm: [270, 100]
moving:
  - {motion: random_walk, radius_cm: 8, start_cm: [220, 60], speed_cm_s: [3, 6]}
max_episode_steps: 800
