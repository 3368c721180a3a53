"""dyadbot: two tabletop robots hold a conversation with their bodies.

Core contracts live here: the SMPL-X layout (`dyadbot.smplx_layout`), the motion format
(`dyadbot.motion.DyadMotion`), robot joint trajectories (`dyadbot.trajectory.Trajectory`)
and robot descriptions (`dyadbot.robot.RobotDescription`).
"""

__version__ = "0.1.0"
