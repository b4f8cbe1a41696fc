"""The mocap relay: validation, gates, decimation, health, ODOMETRY building and the TIMESYNC responder."""

from spero_onboard.relay.messages import BodyPose, MocapHealth, OdometryOut
from spero_onboard.relay.odometry import odometry_message
from spero_onboard.relay.relay import MocapRelay
from spero_onboard.relay.timesync import timesync_reply

__all__ = ["BodyPose", "MocapHealth", "MocapRelay", "OdometryOut", "odometry_message", "timesync_reply"]
