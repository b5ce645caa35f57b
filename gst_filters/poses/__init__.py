"""Poses: the rig's forward kinematics, skinning, pose and motion specs,
skin weights carried to a garment, and the garment's motion on a moving body
(docs/poses.md)."""
