# A tiny ROS map_server map (made by scripts/make_tiny_ros_map.py): 60 x 40 px at 5 cm/px.
image: tiny_room.pgm
resolution: 0.05
origin: [-1.5, -1.0, 0.0]
negate: 0
occupied_thresh: 0.65
free_thresh: 0.196
