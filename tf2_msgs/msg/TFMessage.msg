# A batch of transforms, as sent on /tf and /tf_static: each one maps coordinates in
# child_frame_id to header.frame_id (the parent) at header.stamp.
geometry_msgs/TransformStamped[] transforms
