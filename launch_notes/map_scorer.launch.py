"""Run map_scorer beside a localiser.

    ros2 launch map_scorer.launch.py params_file:=/path/to/map_scorer/config/map_scorer.yaml \
        map_scorer_bin:=/path/to/map_scorer state_dir:=$HOME/.ros/map_scorer

map_scorer is a plain executable (not an ament package), so the launch starts it with
ExecuteProcess and passes the usual --ros-args itself.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, ExecuteProcess
from launch.substitutions import LaunchConfiguration


def generate_launch_description():
    params_file = LaunchConfiguration("params_file")
    binary = LaunchConfiguration("map_scorer_bin")
    state_dir = LaunchConfiguration("state_dir")
    pose_topic = LaunchConfiguration("pose_topic")
    return LaunchDescription([
        DeclareLaunchArgument("params_file", description="config/map_scorer.yaml or your copy"),
        DeclareLaunchArgument("map_scorer_bin", default_value="map_scorer"),
        DeclareLaunchArgument("state_dir", default_value="map_scorer_state"),
        DeclareLaunchArgument("pose_topic", default_value="/localisation/pose",
                              description="your localiser's pose topic"),
        ExecuteProcess(
            cmd=[binary, "--ros-args",
                 "-r", "__node:=map_scorer",
                 "--params-file", params_file,
                 "-p", ["state_dir:=", state_dir],
                 "-r", ["/localisation/pose:=", pose_topic]],
            output="screen",
            # SIGINT ends the drive cleanly (persist, refit, publish) before exiting.
            sigterm_timeout="20",
        ),
    ])
