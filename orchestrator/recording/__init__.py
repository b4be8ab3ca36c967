"""What a run leaves and how it is read back: the MCAP recording in the bus's own bytes, written,
read, salvaged and recovered (:mod:`mcap_file`); a recording replayed into a fresh block
(:mod:`replay`), exported as a ROS 2 bag (:mod:`rosbag`), or a run served live to Foxglove
(:mod:`live`)."""
