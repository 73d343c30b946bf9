"""Reading robot logs and images (MCAP, rosbag2, folders, video, camera geometry); writing results (JSON lines, rerun, MCAP)."""
