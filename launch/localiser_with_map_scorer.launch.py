"""Your localiser and map_scorer together, in one namespace.

    ros2 launch map_scorer localiser_with_map_scorer.launch.py \
        localiser_package:=my_ekf localiser_executable:=ekf_node \
        localiser_params:=/path/to/ekf.yaml namespace:=robot1 \
        pose_topic:=ekf/pose matches_topic:=ekf/matched_landmarks

The localiser is yours: name its package, executable and parameter file. map_scorer comes
from this package's map_scorer.launch.py, which takes the rest of the arguments (params_file,
state_dir, pose_topic, matches_topic, prior_map_topic: what your localiser publishes; relative
names meet in `namespace`). To run the localiser on map_scorer's pruned map, remap its map
input to `map_scorer/pruned_map` and set map_scorer's `localiser_map_topic` to the same (in
your copy of the parameter file): launch_notes/README.md, "Two maps", says when that is right.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, IncludeLaunchDescription
from launch.conditions import IfCondition, UnlessCondition
from launch.launch_description_sources import PythonLaunchDescriptionSource
from launch.substitutions import LaunchConfiguration, PythonExpression
from launch_ros.actions import Node


def generate_launch_description():
    namespace = LaunchConfiguration("namespace")
    localiser_params = LaunchConfiguration("localiser_params")
    has_params = PythonExpression(["'", localiser_params, "' != ''"])
    localiser = dict(
        package=LaunchConfiguration("localiser_package"),
        executable=LaunchConfiguration("localiser_executable"),
        name=LaunchConfiguration("localiser_name"),
        namespace=namespace,
        output="screen",
    )
    scorer_launch = os.path.join(get_package_share_directory("map_scorer"), "launch", "map_scorer.launch.py")
    return LaunchDescription([
        DeclareLaunchArgument("localiser_package", description="your localiser's package"),
        DeclareLaunchArgument("localiser_executable", description="your localiser's executable"),
        DeclareLaunchArgument("localiser_name", default_value="localiser",
                              description="your localiser's node name"),
        DeclareLaunchArgument("localiser_params", default_value="",
                              description="your localiser's parameter file ('' for none)"),
        DeclareLaunchArgument("namespace", default_value="", description="the namespace of both nodes"),
        # The localiser, with or without its parameter file.
        Node(**localiser, parameters=[localiser_params], condition=IfCondition(has_params)),
        Node(**localiser, condition=UnlessCondition(has_params)),
        IncludeLaunchDescription(PythonLaunchDescriptionSource(scorer_launch),
                                 launch_arguments={"namespace": namespace}.items()),
    ])
