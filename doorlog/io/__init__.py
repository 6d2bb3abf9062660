"""Reading and writing HSR logs: MCAP, ROS 1 bags and ROS 2 bag folders behind one API."""

from doorlog.io.frames import RGBDFrame, depth_to_metres, iter_rgbd_frames, pick_topic
from doorlog.io.reader import LogReader, LogSummary, TopicSummary, detect_format, open_log
from doorlog.io.records import Message
from doorlog.io.tf import TFBuffer

__all__ = [
    "LogReader",
    "LogSummary",
    "Message",
    "RGBDFrame",
    "TFBuffer",
    "TopicSummary",
    "depth_to_metres",
    "detect_format",
    "iter_rgbd_frames",
    "open_log",
    "pick_topic",
]
