"""The robot (paper §2.1): COMAN's lower body from the reference data (masses, inertias,
joint frames and limits, series-elastic joints, sole corners), its kinematics (forward
kinematics, whole-body CoM, static joint torques), closed-form leg inverse kinematics, and the
URDF generated from the table."""
