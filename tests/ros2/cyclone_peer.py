"""A ROS 2 peer on Eclipse Cyclone DDS (PyPI cyclonedds 11), nobody's code here, for
tests/ros2.rs: the driver's topics with ROS 2's names, types and CDR.

usage: cyclone_peer.py MODE OUT.json [SECONDS]
  listen-cmd-vel   take rt/robotnik_base_control/cmd_vel for SECONDS; write what came
  drive            publish Twist (0.4, 0, 0.2) at 100 Hz for SECONDS and take the odometry
  odometry         publish odometry of a base moving at 0.3 m/s along x at 100 Hz for SECONDS,
                   then stop publishing; take cmd_vel meanwhile
  bad-twists       publish NaN and 1e6 twists, then good ones, for SECONDS
  wrong-types      publish, for SECONDS, on the driver's topics under other type names:
                   TwistStamped on cmd_vel (as some ROS 2 controllers do) and Odometry
                   named without its trailing underscore on odom
  short-types      publish, for SECONDS, types of the right names whose fields are not the
                   messages' (a peer with another IDL): their CDR does not decode as them
"""
import json
import math
import sys
import time
from dataclasses import dataclass, field

from cyclonedds.core import Qos, Policy
from cyclonedds.domain import DomainParticipant
from cyclonedds.idl import IdlStruct
from cyclonedds.idl.types import array, float64, int32, uint32
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration


@dataclass
class Vector3(IdlStruct, typename="geometry_msgs::msg::dds_::Vector3_"):
    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0


@dataclass
class Twist(IdlStruct, typename="geometry_msgs::msg::dds_::Twist_"):
    linear: Vector3 = field(default_factory=Vector3)
    angular: Vector3 = field(default_factory=Vector3)


@dataclass
class Time(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    sec: int32 = 0
    nanosec: uint32 = 0


@dataclass
class Header(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    stamp: Time = field(default_factory=Time)
    frame_id: str = ""


@dataclass
class Point(IdlStruct, typename="geometry_msgs::msg::dds_::Point_"):
    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0


@dataclass
class Quaternion(IdlStruct, typename="geometry_msgs::msg::dds_::Quaternion_"):
    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0
    w: float64 = 1.0


@dataclass
class Pose(IdlStruct, typename="geometry_msgs::msg::dds_::Pose_"):
    position: Point = field(default_factory=Point)
    orientation: Quaternion = field(default_factory=Quaternion)


@dataclass
class PoseWithCovariance(IdlStruct, typename="geometry_msgs::msg::dds_::PoseWithCovariance_"):
    pose: Pose = field(default_factory=Pose)
    covariance: array[float64, 36] = field(default_factory=lambda: [0.0] * 36)


@dataclass
class TwistWithCovariance(IdlStruct, typename="geometry_msgs::msg::dds_::TwistWithCovariance_"):
    twist: Twist = field(default_factory=Twist)
    covariance: array[float64, 36] = field(default_factory=lambda: [0.0] * 36)


@dataclass
class Odometry(IdlStruct, typename="nav_msgs::msg::dds_::Odometry_"):
    header: Header = field(default_factory=Header)
    child_frame_id: str = ""
    pose: PoseWithCovariance = field(default_factory=PoseWithCovariance)
    twist: TwistWithCovariance = field(default_factory=TwistWithCovariance)


@dataclass
class TwistStamped(IdlStruct, typename="geometry_msgs::msg::dds_::TwistStamped_"):
    header: Header = field(default_factory=Header)
    twist: Twist = field(default_factory=Twist)


@dataclass
class MisnamedOdometry(IdlStruct, typename="nav_msgs::msg::dds_::Odometry"):
    header: Header = field(default_factory=Header)
    child_frame_id: str = ""
    pose: PoseWithCovariance = field(default_factory=PoseWithCovariance)
    twist: TwistWithCovariance = field(default_factory=TwistWithCovariance)


@dataclass
class ShortTwist(IdlStruct, typename="geometry_msgs::msg::dds_::Twist_"):
    x: int32 = 0


@dataclass
class ShortOdometry(IdlStruct, typename="nav_msgs::msg::dds_::Odometry_"):
    frame: int32 = 0


QOS = Qos(Policy.Reliability.Reliable(duration(milliseconds=100)), Policy.History.KeepLast(10))

mode, out_path = sys.argv[1], sys.argv[2]
seconds = float(sys.argv[3]) if len(sys.argv) > 3 else 3.0
dp = DomainParticipant(0)
CMD_VEL = "rt/robotnik_base_control/cmd_vel"
ODOM = "rt/robotnik_base_control/odom"
if mode == "wrong-types":
    twist_type, odometry_type = TwistStamped, MisnamedOdometry
elif mode == "short-types":
    twist_type, odometry_type = ShortTwist, ShortOdometry
else:
    twist_type, odometry_type = Twist, Odometry
cmd_topic = Topic(dp, CMD_VEL, twist_type, qos=QOS)
odom_topic = Topic(dp, ODOM, odometry_type, qos=QOS)
# Let discovery match the peers before anything is sent (a volatile writer's samples before
# the match are not delivered).
DISCOVERY_S = 1.0
out = {"mode": mode, "twist_type": twist_type.__idl_typename__, "odometry_type": odometry_type.__idl_typename__}

if mode == "listen-cmd-vel":
    reader = DataReader(dp, cmd_topic, qos=QOS)
    got = []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        for s in reader.take(N=100):
            got.append([s.linear.x, s.linear.y, s.linear.z, s.angular.x, s.angular.y, s.angular.z])
        time.sleep(0.002)
    out["twists"] = got
elif mode == "drive":
    writer = DataWriter(dp, cmd_topic, qos=QOS)
    reader = DataReader(dp, odom_topic, qos=QOS)
    time.sleep(DISCOVERY_S)
    odom = []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        writer.write(Twist(linear=Vector3(x=0.4), angular=Vector3(z=0.2)))
        for s in reader.take(N=100):
            q = s.pose.pose.orientation
            yaw = math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z))
            odom.append([s.pose.pose.position.x, s.pose.pose.position.y, yaw,
                         s.twist.twist.linear.x, s.twist.twist.angular.z, s.header.frame_id, s.child_frame_id])
        time.sleep(0.01)
    out["odometry"] = odom
elif mode == "odometry":
    writer = DataWriter(dp, odom_topic, qos=QOS)
    reader = DataReader(dp, cmd_topic, qos=QOS)
    time.sleep(DISCOVERY_S)
    got = []
    t0 = time.monotonic()
    while time.monotonic() < t0 + seconds:
        t = time.monotonic() - t0
        m = Odometry(header=Header(frame_id="odom"), child_frame_id="base_footprint")
        m.pose.pose.position.x = 0.3 * t
        m.twist.twist.linear.x = 0.3
        writer.write(m)
        for s in reader.take(N=100):
            got.append(s.linear.x)
        time.sleep(0.01)
    out["twists_while_publishing"] = len(got)
    time.sleep(1.0)
elif mode == "bad-twists":
    writer = DataWriter(dp, cmd_topic, qos=QOS)
    time.sleep(DISCOVERY_S)
    end = time.monotonic() + seconds
    k = 0
    while time.monotonic() < end:
        k += 1
        if k < 50:
            v = float("nan") if k % 2 else 1e6
            writer.write(Twist(linear=Vector3(x=v)))
        else:
            writer.write(Twist(linear=Vector3(x=0.2)))
        time.sleep(0.01)
    out["sent"] = k

elif mode in ("wrong-types", "short-types"):
    twists = DataWriter(dp, cmd_topic, qos=QOS)
    odometry = DataWriter(dp, odom_topic, qos=QOS)
    time.sleep(DISCOVERY_S)
    end = time.monotonic() + seconds
    k = 0
    while time.monotonic() < end:
        k += 1
        if mode == "wrong-types":
            twists.write(TwistStamped(twist=Twist(linear=Vector3(x=0.3))))
            m = MisnamedOdometry(header=Header(frame_id="odom"))
            m.pose.pose.position.x = 0.01 * k
            odometry.write(m)
        else:
            twists.write(ShortTwist(x=k))
            odometry.write(ShortOdometry(frame=k))
        time.sleep(0.01)
    out["sent"] = k

with open(out_path, "w") as f:
    json.dump(out, f)
