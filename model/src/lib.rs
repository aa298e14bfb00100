//! moca-model: the robot model (URDF -> Model, Data workspace, kinematics and dynamics); built by issue 3.
