"""map_scorer as a managed (lifecycle) node: it starts Unconfigured and waits to be driven.

    ros2 launch map_scorer map_scorer_lifecycle.launch.py state_dir:=$HOME/.ros/map_scorer
    ros2 launch map_scorer map_scorer_lifecycle.launch.py use_lifecycle_manager:=true

With `managed: True` the node follows the ROS 2 lifecycle: configure reads the parameters,
opens the state and loads the prior map file; activate subscribes, publishes and serves;
deactivate stops intake (an open drive is ended and persisted); cleanup and shutdown. It
serves the standard `~/change_state`, `~/get_state`, ... services and publishes
`~/transition_event`.

Two ways to drive it, chosen by `use_lifecycle_manager`:
- false (the default): this launch emits launch_ros ChangeState events itself, configure at
  start and activate once the node reports Inactive, as launch_ros' lifecycle example does;
- true: nav2's lifecycle_manager (package nav2_lifecycle_manager) configures and activates it
  with `autostart`, and deactivates, cleans up and shuts it down with the rest of your
  managed nodes. map_scorer has no bond, so the manager's bond is switched off
  (`bond_timeout: 0.0`). To manage it with your own nav2 lifecycle_manager instead, add
  `map_scorer` to that manager's `node_names` (with the same bond_timeout) and leave this
  manager out (`use_lifecycle_manager:=false drive_with_events:=false`).
"""

import os

import lifecycle_msgs.msg
from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, LogInfo, RegisterEventHandler
from launch.conditions import IfCondition
from launch.events import matches_action
from launch.substitutions import LaunchConfiguration, PythonExpression
from launch_ros.actions import LifecycleNode, Node
from launch_ros.event_handlers import OnStateTransition
from launch_ros.events.lifecycle import ChangeState


def generate_launch_description():
    default_params = os.path.join(get_package_share_directory("map_scorer"), "config", "map_scorer.yaml")
    namespace = LaunchConfiguration("namespace")
    use_manager = LaunchConfiguration("use_lifecycle_manager")
    # Events drive the node unless the manager does, or the caller turned them off.
    use_events = IfCondition(PythonExpression([
        "'", LaunchConfiguration("drive_with_events"), "'.lower() == 'true' and '",
        use_manager, "'.lower() != 'true'"]))

    scorer = LifecycleNode(
        package="map_scorer",
        executable="map_scorer",
        name="map_scorer",
        namespace=namespace,
        parameters=[LaunchConfiguration("params_file"),
                    {"state_dir": LaunchConfiguration("state_dir"), "managed": True}],
        remappings=[
            ("localisation/pose", LaunchConfiguration("pose_topic")),
            ("localisation/matched_landmarks", LaunchConfiguration("matches_topic")),
            ("map/landmarks", LaunchConfiguration("prior_map_topic")),
        ],
        output="screen",
        # SIGINT ends the drive cleanly (persist, refit, publish) before exiting.
        sigterm_timeout="20",
    )

    configure = EmitEvent(
        event=ChangeState(lifecycle_node_matcher=matches_action(scorer),
                          transition_id=lifecycle_msgs.msg.Transition.TRANSITION_CONFIGURE),
        condition=use_events,
    )
    activate_when_inactive = RegisterEventHandler(
        OnStateTransition(
            target_lifecycle_node=scorer, start_state="configuring", goal_state="inactive",
            entities=[
                LogInfo(msg="map_scorer is configured (inactive): activating it"),
                EmitEvent(event=ChangeState(
                    lifecycle_node_matcher=matches_action(scorer),
                    transition_id=lifecycle_msgs.msg.Transition.TRANSITION_ACTIVATE)),
            ],
        ),
        condition=use_events,
    )
    manager = Node(
        package="nav2_lifecycle_manager",
        executable="lifecycle_manager",
        name="lifecycle_manager_map_scorer",
        namespace=namespace,
        parameters=[{"autostart": True, "node_names": ["map_scorer"], "bond_timeout": 0.0}],
        output="screen",
        condition=IfCondition(use_manager),
    )

    return LaunchDescription([
        DeclareLaunchArgument("params_file", default_value=default_params,
                              description="the parameter file: the installed config/map_scorer.yaml or your copy"),
        DeclareLaunchArgument("state_dir", default_value="map_scorer_state",
                              description="the state directory (sessions, model, selection)"),
        DeclareLaunchArgument("namespace", default_value="",
                              description="the namespace of the node (and of the lifecycle manager)"),
        DeclareLaunchArgument("pose_topic", default_value="localisation/pose",
                              description="your localiser's pose"),
        DeclareLaunchArgument("matches_topic", default_value="localisation/matched_landmarks",
                              description="your localiser's map_scorer_msgs/MatchedLandmarks, one per scan"),
        DeclareLaunchArgument("prior_map_topic", default_value="map/landmarks",
                              description="the reference map, a latched map_scorer_msgs/LandmarkMap"),
        DeclareLaunchArgument("use_lifecycle_manager", default_value="false",
                              description="true: nav2's lifecycle_manager drives the node (autostart)"),
        DeclareLaunchArgument("drive_with_events", default_value="true",
                              description="false (and no manager): leave the node Unconfigured for your own manager"),
        # The handler first, so that it is in place before the node can reach Inactive.
        activate_when_inactive,
        scorer,
        configure,
        manager,
    ])
