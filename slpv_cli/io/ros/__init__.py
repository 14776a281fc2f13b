"""The ROS message layer shared by every message-log reader (see `columns`)."""
