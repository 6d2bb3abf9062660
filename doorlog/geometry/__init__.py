"""Geometry and grasp stage: 3-D door and handle features, grasp poses, handle tracks, whole-body
IK (see ``docs/grasp.md``)."""
