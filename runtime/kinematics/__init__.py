"""Kinematics: the damped-least-squares whole-body controller on the shared NAO URDF."""

from runtime.kinematics.ik import KinematicsParams, WholeBodyIk, urdf_joint_order

__all__ = ["KinematicsParams", "WholeBodyIk", "urdf_joint_order"]
