"""Run map_scorer beside your localiser (the node as an ament package: build it with colcon).

    ros2 launch map_scorer map_scorer.launch.py state_dir:=$HOME/.ros/map_scorer \
        pose_topic:=/amcl_pose matches_topic:=/ekf/matched_landmarks

Every argument has a default: the installed config/map_scorer.yaml, the input topics the node
reads by default (relative names: under `namespace` when one is given), the root namespace.
SIGINT (Ctrl-C) ends the open drive cleanly (persist, refit, publish) before the node exits.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description():
    default_params = os.path.join(get_package_share_directory("map_scorer"), "config", "map_scorer.yaml")
    params_file = LaunchConfiguration("params_file")
    state_dir = LaunchConfiguration("state_dir")
    return LaunchDescription([
        DeclareLaunchArgument("params_file", default_value=default_params,
                              description="the parameter file: the installed config/map_scorer.yaml or your copy"),
        DeclareLaunchArgument("state_dir", default_value="map_scorer_state",
                              description="the state directory (sessions, model, selection); keep it across runs"),
        DeclareLaunchArgument("namespace", default_value="",
                              description="the namespace of the node, its outputs and its relative input names"),
        DeclareLaunchArgument("node_name", default_value="map_scorer",
                              description="the node's name (the parameter file's section is map_scorer:)"),
        DeclareLaunchArgument("pose_topic", default_value="localisation/pose",
                              description="your localiser's pose"),
        DeclareLaunchArgument("matches_topic", default_value="localisation/matched_landmarks",
                              description="your localiser's map_scorer_msgs/MatchedLandmarks, one per scan"),
        DeclareLaunchArgument("prior_map_topic", default_value="map/landmarks",
                              description="the reference map, a latched map_scorer_msgs/LandmarkMap"),
        Node(
            package="map_scorer",
            executable="map_scorer",
            name=LaunchConfiguration("node_name"),
            namespace=LaunchConfiguration("namespace"),
            parameters=[params_file, {"state_dir": state_dir}],
            # Relative from-names match the node's inputs whether they are written relative or
            # absolute (with the root namespace both resolve to /localisation/...).
            remappings=[
                ("localisation/pose", LaunchConfiguration("pose_topic")),
                ("localisation/matched_landmarks", LaunchConfiguration("matches_topic")),
                ("map/landmarks", LaunchConfiguration("prior_map_topic")),
            ],
            output="screen",
            # SIGINT ends the drive cleanly (persist, refit, publish) before exiting.
            sigterm_timeout="20",
        ),
    ])
